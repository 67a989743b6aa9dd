"""Whole records compiled: the plant and a scripted controller in one numba loop.

The batch runner (:func:`mr_isolation_env.sim.batch_runner.run_peaks_batch`) steps the
plant and calls a compiled twin's ``act_into`` once a control step, from Python. Where
nothing stands between the two — the sensors pass measurements through (no noise, no
delay), no actuators, no state fields in the observation — a twin of
:class:`~.lanes.HierarchicalLanes` or :class:`~.lanes.ClippedOptimalLanes` offers
``closed_loop_block()``: a block of control steps of its lanes in one compiled call, as
:mod:`mr_isolation_env.sim.open_loop` runs the passive rows. The runner finds it by duck
typing (:func:`mr_isolation_env.policy.closed_loop_block`), so ``sim/`` names no controller.

Each lane runs through its record on its own (lanes are independent), calling the same
compiled functions in the same order as the Python loop on one-lane slices of the same
arrays: :func:`~mr_isolation_env.sim.fast_kernel.outputs_lanes_modal`,
:func:`~mr_isolation_env.criteria.running.observe_lanes` (the running J and the scaled,
clipped observation), the cast to float32 the runner makes, the controller's step
(:func:`.kernels.hierarchical_step`, :func:`.kernels.clipped_optimal_step`), the clip
(:func:`~mr_isolation_env.sim.kernel.clip_commands`) and
:func:`~mr_isolation_env.sim.fast_kernel.step_lanes_modal`. The peaks equal the Python
loop's bit for bit (``tests/test_closed_loop.py``).

The sensors and the actuators of a randomised or noisy evaluation run inside the loop
too (``io``, built by the runner): the measurement delay as a ring buffer of the last
D + 1 scaled measurements per lane and the sensor noise from a block of normals the
runner draws before each call, in the order and number the per-step path draws them
(:meth:`~mr_isolation_env.plant.observation.Sensors.postprocess`: one (L, n) draw a
step, so one (steps, L, n) draw is the same stream); the actuator latency as a ring
buffer of the last latency + 1 clipped commands (:meth:`~mr_isolation_env.sim.actuators.Actuators.apply`).
Faults stay on the per-step path. The peaks equal the per-step path's bit for bit
(``tests/test_compiled_randomised.py``).
"""

from __future__ import annotations

from typing import Any, Callable

import numba
import numpy as np
from numba import njit, prange

from mr_isolation_env.compiled import renamed, threads, use_threads
from mr_isolation_env.criteria.running import observe_lanes
from mr_isolation_env.plant.observation import OBS_BOUND
from mr_isolation_env.sim.fast_kernel import outputs_lanes_modal, step_lanes_modal, work_size
from mr_isolation_env.sim.kernel import clip_commands

# the controller kernels are named in the loops (static calls), so numba caches them on disk
from .kernels import clipped_optimal_step, hierarchical_step


@njit(cache=True)
def _sample(l, g, k, G, pl, run, obs, one, first):
    """Lane ``l``'s (the runner's lane ``g`` in ``G``) response sample k into its running J
    and its scaled, clipped measurement ``obs[l]``; False when one is non-finite.
    ``one``, ``first``: (1,) bool scratch (the active and first-sample flags)."""
    (q, qf, zb, w, u, r, cache, y, lam_h, Gg, Gf, Vb, Gfb, P, p, decay, decay_step_half,
     Cb, Cm, rows_m, Dr) = pl
    acc, norm, weights, dt, terms, reward, src, inv_scale, bound = run
    s = slice(l, l + 1)
    one[0] = True
    first[0] = k == 0
    outputs_lanes_modal(qf[s], zb[s], r[s], Cb, Cm, rows_m, Dr, y[s])
    bad = observe_lanes(y[s], G[k, g:g + 1], u[s], first, one, acc[s], norm[s], weights, dt,
                        terms[s], reward[s], src, inv_scale, bound, obs[s])
    return not bad


@njit(cache=True)
def _lane_scratch(pl, cmd):
    """One lane's scratch for :func:`_sample` and :func:`_advance`: the plant step's work
    row, the applied commands (1, 16) and the active / first-sample flags (1,)."""
    return (np.empty((1, work_size(pl[0].shape[1]))), np.empty((1, cmd.shape[1])),
            np.ones(1, dtype=np.bool_), np.zeros(1, dtype=np.bool_))


@njit(cache=True)
def _sense(l, g, k, k0, obs, io, bound, obs32):
    """What lane ``l``'s controller reads at step k (the runner's lane ``g`` in ``io``): its
    measurement ``obs[l]`` delayed by D steps (``dbuf`` (D + 1, L, n), the last D + 1
    measurements; the first one until D newer exist), plus ``noise`` × the block's
    normal ``Z[k − k0, g]``, clipped to
    ±``bound`` and cast to float32 — :meth:`Sensors.postprocess`'s operations in its order."""
    noise, Z, dbuf, lbuf = io
    D = dbuf.shape[0] - 1
    n = obs.shape[1]
    if D > 0:
        if k == 0:
            for j in range(D + 1):
                for i in range(n):
                    dbuf[j, g, i] = obs[l, i]
        else:
            for i in range(n):
                dbuf[k % (D + 1), g, i] = obs[l, i]
        oldest = (k + 1) % (D + 1)
        for i in range(n):
            v = dbuf[oldest, g, i]
            if noise > 0.0:
                v = v + noise * Z[k - k0, g, i]
            obs32[l, i] = np.float32(min(bound, max(-bound, v)))
    else:
        for i in range(n):
            v = obs[l, i]
            if noise > 0.0:
                v = v + noise * Z[k - k0, g, i]
            obs32[l, i] = np.float32(min(bound, max(-bound, v)))


@njit(cache=True)
def _advance(l, g, k, G, pl, n_sub, has_devices, w_step, raw, cmd, io, app, one, work):
    """Clip lane ``l``'s commands, pass them through the latency buffer (``lbuf``
    (latency + 1, L, 16), the runner's lane ``g``: the command of step k − latency, 0 V
    before the first arrives) into ``app`` (1, 16), and step its plant from sample k to
    k + 1 under ``app``; False when a command is non-finite (nothing stepped)."""
    (q, qf, zb, w, u, r, cache, y, lam_h, Gg, Gf, Vb, Gfb, P, p, decay, decay_step_half,
     Cb, Cm, rows_m, Dr) = pl
    noise, Z, dbuf, lbuf = io
    s = slice(l, l + 1)
    if clip_commands(raw[s], cmd[s]) >= 0:
        return False
    lat = lbuf.shape[0] - 1
    if lat == 0:
        for j in range(cmd.shape[1]):
            app[0, j] = cmd[l, j]
    else:
        for j in range(cmd.shape[1]):
            lbuf[k % (lat + 1), g, j] = cmd[l, j]
        for j in range(cmd.shape[1]):
            app[0, j] = lbuf[(k + 1) % (lat + 1), g, j] if k >= lat else 0.0
    one[0] = True
    step_lanes_modal(q[s], zb[s], w[s], u[s], r[s], cache[s], app, G[k, g:g + 1],
                     G[k + 1, g:g + 1], one, lam_h, Gg, Gf, Vb, Gfb, P, p, decay,
                     decay_step_half, n_sub, has_devices, w_step, work)
    return True


def _hierarchical_loop(k0, k1, off, lengths, G, pl, n_sub, has_devices, w_step, run, obs, obs32,
                       raw, cmd, bad_obs, bad_cmd, c, st, io):
    """Samples k0 ≤ k < min(k1, n_l) of every lane l (the runner's lane ``off`` + l in
    ``G`` (n_max, L, 2) and ``io``; n_l = ``lengths[l]``) under the hierarchical rule:
    sample, sense (:func:`_sense`), decide (:func:`.kernels.hierarchical_step` on lane l),
    clip, delay and step (:func:`_advance`). ``c``: the twin's constants, ``st``: its lane
    state, ``io``: (noise, Z, dbuf, lbuf) of the sensors and actuators.
    ``bad_obs[l]``/``bad_cmd[l]`` receive the first step with a non-finite sample /
    command (left as they are otherwise)."""
    (idx, scale, Pc, mode, gain, dtc, ag_idx, ag_scale, PhiT, G0T, G1T, KbT, CbT, zeta, kx,
     kxd_a, kxd_b, seg) = c
    vg, prev_ag, vfresh, x, prev, fresh, m, vd, fd = st
    for l in prange(lengths.shape[0]):
        n = lengths[l]
        if bad_obs[l] >= 0 or bad_cmd[l] >= 0 or k0 >= n:
            continue
        work, app, one, first = _lane_scratch(pl, cmd)
        s = slice(l, l + 1)
        g = off + l
        for k in range(k0, min(k1, n)):
            if not _sample(l, g, k, G, pl, run, obs, one, first):
                bad_obs[l] = k
                break
            if k == n - 1:
                break
            _sense(l, g, k, k0, obs, io, run[8], obs32)
            hierarchical_step(obs32[s], idx, scale, Pc, mode, gain, dtc, ag_idx, ag_scale, vg[s],
                              prev_ag[s], vfresh[s], PhiT, G0T, G1T, KbT, CbT, x[s], prev[s],
                              fresh[s], zeta, kx, kxd_a, kxd_b, seg, m[s], vd[s], raw[s], fd[s])
            if not _advance(l, g, k, G, pl, n_sub, has_devices, w_step, raw, cmd, io, app, one,
                            work):
                bad_cmd[l] = k
                break


def _clipped_optimal_loop(k0, k1, off, lengths, G, pl, n_sub, has_devices, w_step, run, obs,
                          obs32, raw, cmd, bad_obs, bad_cmd, c, st, io):
    """:func:`_hierarchical_loop` under clipped-optimal (:func:`.kernels.clipped_optimal_step`)."""
    idx, scale, Pc, y_idx, y_scale, C, LkT, KT, PhiT, GFT = c
    x, m, yk, fc = st
    for l in prange(lengths.shape[0]):
        n = lengths[l]
        if bad_obs[l] >= 0 or bad_cmd[l] >= 0 or k0 >= n:
            continue
        work, app, one, first = _lane_scratch(pl, cmd)
        s = slice(l, l + 1)
        g = off + l
        for k in range(k0, min(k1, n)):
            if not _sample(l, g, k, G, pl, run, obs, one, first):
                bad_obs[l] = k
                break
            if k == n - 1:
                break
            _sense(l, g, k, k0, obs, io, run[8], obs32)
            clipped_optimal_step(obs32[s], idx, scale, Pc, y_idx, y_scale, C, LkT, KT, PhiT, GFT,
                                 x[s], m[s], yk[s], fc[s], raw[s])
            if not _advance(l, g, k, G, pl, n_sub, has_devices, w_step, raw, cmd, io, app, one,
                            work):
                bad_cmd[l] = k
                break


def _constant_loop(k0, k1, off, lengths, G, pl, n_sub, has_devices, w_step, run, obs, obs32,
                   raw, cmd, bad_obs, bad_cmd, c, st, io):
    """:func:`_hierarchical_loop` under a constant command ``c`` (16,) (the passive
    policies): what they observe is not read, so nothing is sensed; the commands are
    clipped and pass through the latency buffer as any controller's."""
    for l in prange(lengths.shape[0]):
        n = lengths[l]
        if bad_obs[l] >= 0 or bad_cmd[l] >= 0 or k0 >= n:
            continue
        work, app, one, first = _lane_scratch(pl, cmd)
        g = off + l
        for k in range(k0, min(k1, n)):
            if not _sample(l, g, k, G, pl, run, obs, one, first):
                bad_obs[l] = k
                break
            if k == n - 1:
                break
            for j in range(raw.shape[1]):
                raw[l, j] = c[j]
            if not _advance(l, g, k, G, pl, n_sub, has_devices, w_step, raw, cmd, io, app, one,
                            work):
                bad_cmd[l] = k
                break


hierarchical_loop = njit(cache=True)(_hierarchical_loop)
hierarchical_loop_parallel = njit(cache=True, parallel=True)(
    renamed(_hierarchical_loop, "_hierarchical_loop_parallel"))
clipped_optimal_loop = njit(cache=True)(_clipped_optimal_loop)
clipped_optimal_loop_parallel = njit(cache=True, parallel=True)(
    renamed(_clipped_optimal_loop, "_clipped_optimal_loop_parallel"))
constant_loop = njit(cache=True)(_constant_loop)
constant_loop_parallel = njit(cache=True, parallel=True)(
    renamed(_constant_loop, "_constant_loop_parallel"))


def _plant(sim: Any, lo: int, hi: int) -> tuple:
    """The :class:`~mr_isolation_env.sim.simulation.Simulator`'s state (lanes lo..hi) and
    constants, in the order :func:`_sample` and :func:`_advance` unpack them."""
    m = sim._modal
    s = slice(lo, hi)
    return (sim._q[s], sim._qf[s], sim._zb[s], sim.w[s], sim.u[s], sim.r[s], sim._cache[s],
            sim._y[s], m.lam_h, m.Gg, m.Gf, m.Vb, m.Gfb, sim._P, sim._p, sim._decay,
            sim._decay_step_half, sim._Cb, sim._Cm, sim._rows_m, sim._Dr)


def block_runner(twin: Any) -> Callable | None:
    """``block(sim, G, lengths, lo, hi, k0, k1, run, bad_obs, bad_cmd, io=None)`` for a
    compiled twin: lanes lo ≤ l < hi of the runner's arrays (the twin's lanes 0 … hi − lo)
    through samples k0 ≤ k < k1. ``run``: (src, inv_scale, acc, norm, weights, dt, terms,
    reward) of :func:`~mr_isolation_env.criteria.running.observe_lanes`; ``io``: the
    sensors and actuators of all the runner's lanes, (noise, Z, dbuf, lbuf) — RMS
    noise-to-signal, the block's normals (k1 − k0 or fewer, L, n) (read only when noise
    > 0), the delay buffer (D + 1, L, n), the latency buffer (latency + 1, L, 16) — or
    None: measurements and commands passed through (:func:`passthrough_io`). None for a
    twin this module does not cover. A policy with an ``open_loop_command`` (the passive
    ones) runs :func:`_constant_loop`: where the sensors are noisy or a latency delays the
    commands, its lanes stay in the same compiled batch as the controllers'."""
    kind = type(twin).__name__
    if kind == "HierarchicalLanes":
        r = twin.reference
        PhiT, G0T, G1T, KbT, CbT = twin._obs_consts
        kx, kxd_a, kxd_b, seg = twin._inv
        consts = (twin._idx, twin._scale, twin._P, twin._mode, float(r.ground_gain),
                  float(r.model.dt), twin._ag_idx, twin._ag_scale, PhiT, G0T, G1T, KbT, CbT,
                  float(r.zeta), kx, kxd_a, kxd_b, seg)

        def state() -> tuple:
            return (twin._vg, twin._prev_ag, twin._vfresh, twin._x, twin._prev, twin._fresh,
                    twin._m, twin._vd, twin.last_desired_force)
        loops = (hierarchical_loop, hierarchical_loop_parallel)
    elif kind == "ClippedOptimalLanes":
        consts = (twin._idx, twin._scale, twin._P, twin._y_idx, twin._y_scale, *twin._lqg)

        def state() -> tuple:
            return twin._x, twin._m, twin._y, twin.last_desired_force
        loops = (clipped_optimal_loop, clipped_optimal_loop_parallel)
    elif getattr(twin, "open_loop_command", None) is not None:
        consts = np.ascontiguousarray(np.broadcast_to(
            np.asarray(twin.open_loop_command, dtype=np.float64), (16,)))

        def state() -> tuple:
            return (np.zeros(1),)
        loops = (constant_loop, constant_loop_parallel)
    else:
        return None

    def block(sim: Any, G: np.ndarray, lengths: np.ndarray, lo: int, hi: int, k0: int, k1: int,
              run: tuple, bad_obs: np.ndarray, bad_cmd: np.ndarray,
              io: tuple | None = None) -> None:
        n = hi - lo
        if getattr(twin, "n_lanes", n) != n:
            twin.reset(n)
        src, inv_scale, acc, norm, weights, dt, terms, reward = run
        s = slice(lo, hi)
        rn = (acc[s], norm[s], weights, float(dt), terms[s], reward[s], src, inv_scale,
              float(OBS_BOUND))
        noise, Z, dbuf, lbuf = io if io is not None else passthrough_io(len(lengths), src.shape[0])
        obs = np.zeros((n, src.shape[0]))
        obs32 = np.zeros((n, src.shape[0]), dtype=np.float32)
        raw = np.zeros((n, 16))
        cmd = np.zeros((n, 16))
        parallel = threads() > 1 and n > 1
        if parallel:
            use_threads(threads())
        loop = loops[1] if parallel else loops[0]
        # lanes handed out one at a time, as in sim.open_loop (records end at different steps)
        with numba.parallel_chunksize(1 if parallel else 0):
            loop(k0, k1, lo, lengths[s], G, _plant(sim, lo, hi), sim.n_sub,
                 sim.model.with_devices, sim.w_step, rn, obs, obs32, raw, cmd, bad_obs[s],
                 bad_cmd[s], consts, state(), (float(noise), Z, dbuf, lbuf))

    return block


def passthrough_io(n_lanes: int, n_obs: int) -> tuple:
    """The ``io`` of sensors and actuators that pass everything through: no noise (an
    empty block of normals), a delay and a latency of 0 steps (one-slot buffers)."""
    return (0.0, np.zeros((0, n_lanes, n_obs)), np.zeros((1, n_lanes, n_obs)),
            np.zeros((1, n_lanes, 16)))
