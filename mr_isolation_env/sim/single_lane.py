"""One control step of the single env in one compiled call.

:class:`~.env.MRBaseIsolationEnv` spends most of a step in the compiled plant, but each
call from Python costs about 55 ns per array argument. This kernel does the whole step —
clip and check the action, advance the plant (:func:`.fast_kernel.step_lanes_modal`),
form the response sample (:func:`.fast_kernel.outputs_lanes_modal`), fold it into the
running J and the reward (:func:`.running_criteria.observe_lanes`) and write the
observation — taking the simulator's and the env's arrays as three buffers with offsets
(:mod:`.arena`). Same functions, same order: results equal the separate calls bit for bit.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..borrow import borrowed, borrowed_shaped
from .fast_kernel import outputs_lanes_modal, step_lanes_modal
from .kernel import clip_commands
from ..criteria.objective import running_objective
from ..criteria.running import observe_lanes

#: :func:`env_step` return codes
OK, BAD_ACTION, BAD_RESPONSE = 0, 1, 2
#: order of the env's arrays in its arena; ``scalars`` is (dt, observation bound,
#: 1.0 if the reward subtracts the increment of W(t) else 0.0)
ENV_ARRAYS = ("acc", "norm", "weights", "terms", "reward", "inv_scale", "obs", "scalars",
              "objective_weights", "w_val", "n_total")
#: order of the integer arrays in the step's index (see :func:`step_index`)
INDEX_ARRAYS = ("state_offsets", "constant_offsets", "env_offsets", "rows_m", "src")


def step_index(*parts: np.ndarray) -> np.ndarray:
    """The integer arrays of :data:`INDEX_ARRAYS` in one int64 array: a header of the
    parts' start positions (len(parts) + 1 entries, offsets into the whole array), then the
    parts. One array argument instead of five (each costs ~45 ns to pass, see :mod:`.arena`)."""
    sizes = [len(x) for x in parts]
    head = len(parts) + 1
    starts = head + np.concatenate([[0], np.cumsum(sizes)])
    return np.concatenate([starts, *parts]).astype(np.int64)


@njit(cache=True, inline="always")
def _part(buf, off, i):
    return buf[off[i]:off[i + 1]]


@njit(cache=True)
def env_step(state, consts, index, env, action, ground, k, y_hist, volt_hist, cmd_hist, obs32):
    """Advance the one-lane plant from sample k to k + 1 under ``action`` (16 commands).

    ``state``: the simulator's state arena (q, z_b, w, u, r, cache, y, work); ``consts``:
    its constants (see :data:`.simulation.FAST_CONSTANTS`); ``env``: the env's arena
    (:data:`ENV_ARRAYS`); ``index``: their offsets, the modal output rows and the
    observation sources (:func:`step_index`); ``ground`` (N, 2) m/s²; the histories
    receive row k (command) or k + 1 (sample, voltage); ``obs32`` the float32
    observation. Returns OK, BAD_ACTION or BAD_RESPONSE.

    The arguments are :func:`..borrow.borrowed` (the caller holds them for the call), so the
    ~40 views below and the kernels' row views cost no reference counting.
    """
    state, consts, env, ground = borrowed(state), borrowed(consts), borrowed(env), borrowed(ground)
    y_hist, volt_hist, cmd_hist = borrowed(y_hist), borrowed(volt_hist), borrowed(cmd_hist)
    action, index = borrowed(action), borrowed(index)
    so, co, eo = _part(index, index, 0), _part(index, index, 1), _part(index, index, 2)
    rows_m, src = _part(index, index, 3), _part(index, index, 4)
    nd = volt_hist.shape[1]
    ny = y_hist.shape[1]
    nm = (so[1] - so[0]) // 2  # modes (complex: two floats each)
    nr = rows_m.shape[0]
    no = src.shape[0]
    q = borrowed_shaped(_part(state, so, 0).view(np.complex128), (1, nm))
    zb = borrowed_shaped(_part(state, so, 1), (1, 6))
    w = borrowed_shaped(_part(state, so, 2), (1, nd))
    u = borrowed_shaped(_part(state, so, 3), (1, nd))
    r = borrowed_shaped(_part(state, so, 4), (1, nd))
    cache = borrowed_shaped(_part(state, so, 5), (1, nd, 7))
    y = borrowed_shaped(_part(state, so, 6), (1, ny))
    work = borrowed_shaped(_part(state, so, 7), (1, so[8] - so[7]))
    lam_h = _part(consts, co, 0).view(np.complex128)
    Gg = borrowed_shaped(_part(consts, co, 1).view(np.complex128), (nm, 2))
    Gf = borrowed_shaped(_part(consts, co, 2).view(np.complex128), (nm, 3))
    Vb = borrowed_shaped(_part(consts, co, 3).view(np.complex128), (6, nm))
    Gfb = borrowed_shaped(_part(consts, co, 4), (6, 3))
    P = borrowed_shaped(_part(consts, co, 5), (nd, 3))
    p = borrowed_shaped(_part(consts, co, 6), (nd, (co[7] - co[6]) // nd))
    Cb = borrowed_shaped(_part(consts, co, 7), (ny, 6))
    Cm = borrowed_shaped(_part(consts, co, 8), (nr, 2 * nm))
    Dr = borrowed_shaped(_part(consts, co, 9), (ny, nd))
    sc = _part(consts, co, 10)
    acc = borrowed_shaped(_part(env, eo, 0), (1, eo[1] - eo[0]))
    norm = borrowed_shaped(_part(env, eo, 1), (1, eo[2] - eo[1]))
    weights = _part(env, eo, 2)
    terms = borrowed_shaped(_part(env, eo, 3), (1, eo[4] - eo[3]))
    reward = _part(env, eo, 4)
    inv_scale = _part(env, eo, 5)
    obs = borrowed_shaped(_part(env, eo, 6), (1, no))
    esc = _part(env, eo, 7)

    cmd = cmd_hist[k:k + 1]
    if clip_commands(action.reshape((1, nd)), cmd) >= 0:
        return BAD_ACTION
    flags = np.ones(1, dtype=np.bool_)
    step_lanes_modal(q, zb, w, u, r, cache, cmd, ground[k:k + 1], ground[k + 1:k + 2], flags,
                     lam_h, Gg, Gf, Vb, Gfb, P, p, sc[0], sc[1], int(sc[3]), sc[4] != 0.0, sc[2],
                     work)
    outputs_lanes_modal(q.view(np.float64), zb, r, Cb, Cm, rows_m, Dr, y)
    y_hist[k + 1] = y[0]
    volt_hist[k + 1] = u[0]
    first = np.zeros(1, dtype=np.bool_)
    bad = observe_lanes(y, ground[k + 1:k + 2], u, first, flags, acc, norm, weights, esc[0],
                        terms, reward, src, inv_scale, esc[1], obs)
    for i in range(no):
        obs32[i] = obs[0, i]
    return BAD_RESPONSE if bad else OK


@njit(cache=True)
def env_step_reward(state, consts, index, env, action, ground, k, y_hist, volt_hist, cmd_hist,
                    obs32):
    """:func:`env_step`, then the reward and the termination quantity in the same call.

    From the env's arena: ``n_total`` (1,) samples of the whole record,
    ``objective_weights`` (9,), ``w_val`` (1,) the weighted running J W(t) (updated in
    place), and the third scalar: if set, the reward is r = (dense terms) − (W(t+1) − W(t))
    (:mod:`..criteria.objective`), else the dense terms alone. Returns (status, r, isolator
    displacement in m) — the last is the step's isolator term times its normaliser
    (SPEC §6, J3's numerator), for ``stroke_limit``. The arithmetic is that of the
    separate calls, so r is the same to the bit.
    """
    status = env_step(state, consts, index, env, action, ground, k, y_hist, volt_hist,
                      cmd_hist, obs32)
    if status != OK:
        return status, 0.0, 0.0
    env, index = borrowed(env), borrowed(index)
    eo = _part(index, index, 2)
    reward = _part(env, eo, 4)[0]
    if _part(env, eo, 7)[2] != 0.0:
        acc = borrowed_shaped(_part(env, eo, 0), (1, eo[1] - eo[0]))
        norm = borrowed_shaped(_part(env, eo, 1), (1, eo[2] - eo[1]))
        w_val = _part(env, eo, 9)
        before = w_val[0]
        running_objective(acc, norm, _part(env, eo, 10), _part(env, eo, 8),
                          np.ones(1, dtype=np.bool_), w_val)
        reward -= w_val[0] - before
    iso = _part(env, eo, 3)[2] * _part(env, eo, 1)[2]
    return status, reward, iso


def direct_entry(dispatcher, args: tuple):
    """The compiled entry point of a numba ``dispatcher`` for the types of ``args``
    (compiled or loaded from the cache if needed): calling it skips numba's type dispatch,
    ~0.5 µs of the 11-argument :func:`env_step_reward`. It checks no types: pass only
    arguments of exactly these types (same dtypes, dimensions, layouts, writability).
    Returns the dispatcher itself where numba does not expose the overload."""
    try:
        sig = tuple(dispatcher.typeof_pyval(x) for x in args)
        return dispatcher.compile(sig)
    except Exception:  # pragma: no cover - a numba without these internals
        return dispatcher
