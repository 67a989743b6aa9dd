"""Running the plant: a batched simulator and the episode runner (SPEC §1.4, §2).

:class:`Simulator` holds L independent lanes (buildings) of one :class:`BuildingModel`
and advances them one control step (dt = 0.005 s) at a time with the compiled kernel
(:mod:`.kernel`). :func:`simulate` runs one record under a policy and returns a
:class:`ResponseHistory`; :func:`uncontrolled_response` caches the no-device response.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable

import numpy as np

from .arena import Arena
from ..compiled import ParallelChooser
from ..plant.damper import W_STEP
from .fast_kernel import (
    ModalPlant,
    modal_output_rows,
    modal_plant,
    outputs_active_lanes,
    outputs_active_lanes_parallel,
    outputs_lanes_modal,
    outputs_lanes_modal_parallel,
    step_lanes_modal,
    step_lanes_modal_parallel,
    work_size,
)
from .kernel import clip_commands, outputs_lanes, step_lanes
from .normaliser_cache import _MEMORY as _NORMALISER_MEMORY
from .normaliser_cache import cached_peaks
from ..plant.model import N_DEVICES, N_STATE, BuildingModel
from ..plant.observation import Sensors
from ..plant.responses import N_OUTPUTS, ResponseHistory, output_maps

#: control / observation period (s), SPEC §1.4
DT = 0.005
#: default integration sub-steps per control step (SPEC §1.4 and §9 convergence)
N_SUB = 4
#: order of the fast kernel's constants in :attr:`Simulator.constants`
FAST_CONSTANTS = ("lam_h", "Gg", "Gf", "Vb", "Gfb", "P", "p", "Cb", "Cm", "Dr", "scalars")


class Simulator:
    """L lanes of the plant, stepped together (physics only, no Gymnasium).

    ``dt``: control period (s); ``n_sub``: integration sub-steps per control step;
    ``w_step``: RK4 step bound of the damper's w-integration (ρ·|Δd|); ``fast``: use the
    modal, parallel kernel (:mod:`.fast_kernel`) instead of the dense reference
    (:mod:`.kernel`) — same scheme, same results to rounding.

    ``parallel``: ``None`` (default) lets :attr:`chooser` pick the serial or the parallel
    builds at every :meth:`step` (see :mod:`mr_isolation_env.compiled`: enough active
    lanes, and measured to be faster); True/False forces them. :meth:`outputs` and the
    caller's observation kernel follow :attr:`parallel`, the mode of the current step.
    Results are bit for bit the same either way.
    """

    def __init__(self, model: BuildingModel, n_lanes: int = 1, dt: float = DT,
                 n_sub: int = N_SUB, w_step: float = W_STEP, fast: bool = True,
                 parallel: bool | None = None) -> None:
        if int(n_lanes) != n_lanes or n_lanes < 1:
            raise ValueError(f"n_lanes must be a whole number ≥ 1, got {n_lanes}")
        if int(n_sub) != n_sub or n_sub < 1:
            raise ValueError(f"n_sub must be a whole number ≥ 1, got {n_sub}")
        if not (np.isfinite(w_step) and w_step > 0):
            raise ValueError(f"w_step must be positive, got {w_step}")
        self.model = model
        self.dt = float(dt)
        self.n_sub = int(n_sub)
        self.w_step = float(w_step)
        self.n_lanes = int(n_lanes)
        self.fast = bool(fast)
        h = self.dt / self.n_sub
        self._Phi, self._Gg, self._Gf = _discretized(model, h)
        self._P = np.ascontiguousarray(model.P)
        self._p = np.ascontiguousarray(model.device_p)  # (16, 25), one row per device
        eta = model.damper.eta
        self._decay = float(np.exp(-eta * h))
        self._decay_step_half = float(np.exp(-eta * self.dt / 2))
        self._Cz, self._Dr = output_maps(model)
        L = self.n_lanes
        state = [("q", (L, 27), np.complex128), ("zb", (L, 6), np.float64),
                 ("w", (L, N_DEVICES), np.float64), ("u", (L, N_DEVICES), np.float64),
                 ("r", (L, N_DEVICES), np.float64), ("cache", (L, N_DEVICES, 7), np.float64),
                 ("y", (L, N_OUTPUTS), np.float64), ("work", (L, work_size(27)), np.float64)]
        #: per-lane state in one buffer (see :mod:`.arena`): q, z_b, w, u, r, cache, y, and
        #: the fast step's scratch ``work`` (content never read)
        self.state = Arena(state)
        self._cache[:] = np.nan
        self._z = np.zeros((L, N_STATE))
        if self.fast:
            self._modal = m = _modal(model, h)
            # z = 2 Re(q Vᵀ) as two real products of contiguous operands: numpy's complex
            # matmul on the arena's q (complex, not 16-byte aligned) and Vᵀ (a strided view)
            # skips BLAS, ~7.5 ms at L = 64 against ~0.06 ms (the privileged critic's
            # plant_state reads it at every control step)
            self._VrT = np.ascontiguousarray(m.V.real.T)
            self._ViT = np.ascontiguousarray(m.V.imag.T)
            self._Cb, self._Cm, self._rows_m = _modal_outputs(self._Cz, m.V)
            consts = {"lam_h": m.lam_h, "Gg": m.Gg, "Gf": m.Gf, "Vb": m.Vb, "Gfb": m.Gfb,
                      "P": self._P, "p": self._p, "Cb": self._Cb, "Cm": self._Cm, "Dr": self._Dr,
                      "scalars": np.array([self._decay, self._decay_step_half, self.w_step,
                                           self.n_sub, float(model.with_devices)])}
            #: a packed copy of the fast kernel's constants, in :data:`FAST_CONSTANTS` order,
            #: for the single env's fused step (:mod:`.single_lane`)
            self.constants = Arena([(k, consts[k].shape, consts[k].dtype.type) for k in FAST_CONSTANTS])
            for k in FAST_CONSTANTS:
                self.constants[k][...] = consts[k]
        #: picks the serial or the parallel builds at each step (fast path only)
        self.chooser = ParallelChooser(self.n_lanes, forced=parallel if self.fast else False)
        self._all = np.ones(n_lanes, dtype=np.bool_)

    @property
    def parallel(self) -> bool:
        """Whether the current step runs the parallel builds (set by :meth:`step`)."""
        return self.chooser.parallel

    # the mutable state lives in self.state; these are views of it (rebuilt on copy/pickle)
    w = property(lambda self: self.state.views["w"], doc="hysteretic variables w (L, 16)")
    u = property(lambda self: self.state.views["u"], doc="effective normalised voltages (L, 16)")
    r = property(lambda self: self.state.views["r"], doc="device resisting forces r (L, 16), kN")
    _q = property(lambda self: self.state.views["q"])
    _qf = property(lambda self: self.state.views["q"].view(np.float64))  # (L, 54) (Re, Im) pairs
    _zb = property(lambda self: self.state.views["zb"])
    _y = property(lambda self: self.state.views["y"])
    _cache = property(lambda self: self.state.views["cache"])
    _work = property(lambda self: self.state.views["work"])  # the fast step's scratch

    @property
    def z(self) -> np.ndarray:
        """Plant states (L, 54) (reconstructed from the modal state on the fast path)."""
        if self.fast:
            q = self._q
            return 2.0 * (q.real @ self._VrT - q.imag @ self._ViT)
        return self._z

    def reset(self, lanes: np.ndarray | None = None) -> None:
        """Put lanes (all by default) at rest: zero state, w = 0, zero voltage."""
        sel = slice(None) if lanes is None else lanes
        for a in (self._z, self._q, self._zb, self.w, self.u, self.r):
            a[sel] = 0.0
        self._cache[sel] = np.nan

    def step(self, commands: np.ndarray, ag0: np.ndarray, ag1: np.ndarray,
             active: np.ndarray | None = None) -> None:
        """Advance one control step with commands (L,16) ∈ [0,1] held, ground (L,2) at ends."""
        act = self._all if active is None else active
        if self.fast:
            m = self._modal
            n_active = self.n_lanes if active is None else int(np.count_nonzero(act))
            par = self.chooser.tick(n_active)
            step_modal = step_lanes_modal_parallel if par else step_lanes_modal
            step_modal(self._q, self._zb, self.w, self.u, self.r, self._cache, commands,
                       ag0, ag1, act, m.lam_h, m.Gg, m.Gf, m.Vb, m.Gfb, self._P, self._p,
                       self._decay, self._decay_step_half, self.n_sub, self.model.with_devices,
                       self.w_step, self._work)
        else:
            step_lanes(self._z, self.w, self.u, self.r, self._cache, commands, ag0, ag1, act,
                       self._Phi, self._Gg, self._Gf, self._P, self._p, self._decay,
                       self._decay_step_half, self.n_sub, self.model.with_devices, self.w_step)

    def outputs(self, active: np.ndarray | None = None) -> np.ndarray:
        """Current response samples (L, N_OUTPUTS); a view overwritten by the next call.

        ``active`` (L,) bool: form only these lanes' samples, leaving the other rows as the
        last call left them — right for lanes frozen (not stepped) since that call."""
        if self.fast:
            if active is None or active.all():
                outputs_modal = outputs_lanes_modal_parallel if self.parallel else outputs_lanes_modal
                outputs_modal(self._qf, self._zb, self.r, self._Cb, self._Cm, self._rows_m,
                              self._Dr, self._y)
            else:
                some = outputs_active_lanes_parallel if self.parallel else outputs_active_lanes
                some(self._qf, self._zb, self.r, self._Cb, self._Cm, self._rows_m, self._Dr,
                     self._y, active)
        else:
            outputs_lanes(self._z, self.r, self._Cz, self._Dr, self._y)
        return self._y

    def disconnect(self, devices) -> None:
        """Device faults (:mod:`..plant.faults`): ``devices`` (indices 0–15) carry no force
        from now on in every lane (force functions zeroed, force and w reset to 0)."""
        from ..plant.uncertainty import FORCE_INDEX

        devs = np.asarray(devices, dtype=np.int64)
        p = self._p.copy()
        p[np.ix_(devs, FORCE_INDEX)] = 0.0
        self._set_device_p(p)
        self.w[:, devs] = 0.0
        self.r[:, devs] = 0.0

    def reconnect(self) -> None:
        """Undo :meth:`disconnect`: every device has the model's parameters again."""
        self._set_device_p(np.ascontiguousarray(self.model.device_p))

    def _set_device_p(self, p: np.ndarray) -> None:
        self._p[...] = p
        if self.fast:
            self.constants["p"][...] = p
        self._cache[:] = np.nan  # the cached κ_ẋ, κ_w were computed with the old rows

    def check_finite(self) -> None:
        """Raise a diagnostic if any lane's state went non-finite."""
        state = self._zb if self.fast else self._z
        bad = ~np.isfinite(state).all(axis=1) | ~np.isfinite(self.r).all(axis=1)
        if bad.any():
            raise FloatingPointError(
                f"non-finite plant state in lane(s) {np.flatnonzero(bad).tolist()}: "
                "check the record and the damper parameters")


def _modal_outputs(Cz: np.ndarray, V: np.ndarray):
    base = np.r_[24:27, 51:54]
    Cb = np.ascontiguousarray(Cz[:, base])
    rest = Cz.copy()
    rest[:, base] = 0.0
    rows = np.flatnonzero(np.any(rest != 0.0, axis=1))
    Cm = modal_output_rows(rest[rows] @ V)
    return Cb, Cm, rows.astype(np.int64)


_MODAL_CACHE: OrderedDict = OrderedDict()


def _modal(model: BuildingModel, h: float) -> ModalPlant:
    key = (model.key, round(h, 12))
    if key not in _MODAL_CACHE:
        Phi, Gg, Gf = _discretized(model, h)
        _MODAL_CACHE[key] = modal_plant(model.continuous[0], Phi, Gg, Gf, h)
        if len(_MODAL_CACHE) > 16:
            _MODAL_CACHE.popitem(last=False)
    return _MODAL_CACHE[key]


_DISCRETE_CACHE: OrderedDict = OrderedDict()


def _discretized(model: BuildingModel, h: float):
    key = (model.key, round(h, 12))
    if key not in _DISCRETE_CACHE:
        mats = tuple(np.ascontiguousarray(m) for m in model.discretize(h))
        _DISCRETE_CACHE[key] = mats
        if len(_DISCRETE_CACHE) > 16:
            _DISCRETE_CACHE.popitem(last=False)
    return _DISCRETE_CACHE[key]


Policy = Callable[[np.ndarray], np.ndarray]


def _check_ground(ground: np.ndarray, what: str = "ground") -> np.ndarray:
    ground = np.ascontiguousarray(ground, dtype=float)
    if ground.ndim != 2 or ground.shape[1] != 2 or ground.shape[0] < 2:
        raise ValueError(f"{what} must have shape (N ≥ 2, 2), got {ground.shape}")
    if not np.all(np.isfinite(ground)):
        raise ValueError(f"{what} acceleration has non-finite samples")
    return ground


def policy_commands(policy: Callable[[np.ndarray], np.ndarray], obs: np.ndarray,
                    out: np.ndarray, k: int) -> None:
    """Call a batch policy and write its commands, clipped to [0, 1], into ``out`` (L, 16)."""
    c = np.ascontiguousarray(policy(obs), dtype=np.float64).reshape(out.shape)
    if clip_commands(c, out) >= 0:
        raise ValueError(f"policy returned non-finite commands at step {k}")


def report_progress(progress: Callable[[int], None] | None, k: int, n_max: int) -> None:
    """Tell ``progress`` about every 500 steps done, and the remainder at the last step."""
    if progress is None:
        return
    if (k + 1) % 500 == 0:
        progress(500)
    elif k + 1 == n_max - 1:
        progress((n_max - 1) % 500)


def padded_grounds(grounds: list[np.ndarray], who: str) -> tuple[np.ndarray, np.ndarray]:
    """Check records and stack them time-major, zero-padded: (G (n_max, L, 2), lengths (L,))."""
    grounds = [_check_ground(g, f"ground[{i}]") for i, g in enumerate(grounds)]
    if not grounds:
        raise ValueError(f"{who} needs at least one record")
    lengths = np.array([g.shape[0] for g in grounds])
    G = np.zeros((int(lengths.max()), len(grounds), 2))
    for i, g in enumerate(grounds):
        G[: len(g), i] = g
    return G, lengths


def simulate_batch(model: BuildingModel, grounds: list[np.ndarray], policy: Policy | None = None,
                   *, sensors: Sensors | None = None, dt: float = DT, n_sub: int = N_SUB,
                   w_step: float = W_STEP, labels: list[str] | None = None,
                   progress: Callable[[int], None] | None = None,
                   fast: bool = True) -> list[ResponseHistory]:
    """Run several records at once, one lane each (records may differ in length).

    ``policy(observations (L, n)) -> commands (L, 16)`` is called at every t_k with the
    observations of all lanes (lanes past their record's end are frozen and their
    commands ignored); commands are clipped to [0, 1] and held until t_{k+1}.
    ``policy=None`` (or a model without devices) applies zero commands. ``progress(n)``
    is called every 500 steps with the number of steps just done.
    """
    G, lengths = padded_grounds(grounds, "simulate_batch")
    n_max, L = G.shape[:2]
    sim = Simulator(model, L, dt, n_sub, w_step, fast)
    sensors = sensors or Sensors()
    sensors.reset()
    y = np.zeros((L, n_max, N_OUTPUTS))
    volt = np.zeros((L, n_max, N_DEVICES))
    cmd_hist = np.zeros((L, n_max, N_DEVICES))
    cmd = np.zeros((L, N_DEVICES))
    controlled = model.with_devices and policy is not None
    active = np.ones(L, dtype=np.bool_)
    for k in range(n_max - 1):
        yk = sim.outputs()
        y[:, k] = yk
        volt[:, k] = sim.u
        if controlled:
            obs = sensors.measure(yk, G[k], sim.u)
            policy_commands(policy, obs, cmd, k)
        cmd_hist[:, k] = cmd
        np.less(k + 1, lengths, out=active)
        sim.step(cmd, G[k], G[k + 1], active)
        report_progress(progress, k, n_max)
    y[:, n_max - 1] = sim.outputs()
    volt[:, n_max - 1] = sim.u
    sim.check_finite()
    labels = labels or [""] * L
    out = []
    for i, n in enumerate(lengths):
        cmd_hist[i, n - 1] = cmd_hist[i, max(n - 2, 0)]
        out.append(ResponseHistory(y=y[i, :n], ground=np.ascontiguousarray(G[:n, i]), dt=dt,
                                   voltage=volt[i, :n],
                                   command=cmd_hist[i, :n], with_devices=model.with_devices,
                                   label=labels[i]))
    return out


def simulate(model: BuildingModel, ground: np.ndarray, policy: Policy | None = None, *,
             sensors: Sensors | None = None, dt: float = DT, n_sub: int = N_SUB,
             w_step: float = W_STEP, label: str = "", fast: bool = True) -> ResponseHistory:
    """Run one record (ground (N,2), m/s², sampled at dt) under ``policy``.

    ``policy(observation) -> 16 commands`` is called at every t_k with the observation
    of the sample at t_k (see :mod:`mr_isolation_env.plant.observation`); its commands are clipped to [0,1]
    and held until t_{k+1}. ``policy=None`` (or a model without devices) applies zero.
    """
    batch_policy = None
    if policy is not None:
        def batch_policy(obs: np.ndarray) -> np.ndarray:
            return np.asarray(policy(obs[0]), dtype=float).reshape(1, N_DEVICES)
    return simulate_batch(model, [ground], batch_policy, sensors=sensors, dt=dt, n_sub=n_sub,
                          w_step=w_step, labels=[label], fast=fast)[0]


_UNCONTROLLED_CACHE: OrderedDict = OrderedDict()


def uncontrolled_response(model: BuildingModel, ground: np.ndarray, *, dt: float = DT,
                          n_sub: int = N_SUB, cache_key: object = None) -> ResponseHistory:
    """The no-device response to ``ground``, simulated once and cached (LRU, 8 histories).

    ``cache_key`` identifies the excitation (e.g. record, orientation, intensity); by
    default the ground array's bytes are hashed.
    """
    unc = model.uncontrolled() if model.with_devices else model
    if cache_key is None:
        import hashlib

        cache_key = hashlib.sha1(np.ascontiguousarray(ground, dtype=float).tobytes()).hexdigest()
    key = (unc.key, cache_key, dt, n_sub)
    hit = _UNCONTROLLED_CACHE.get(key)
    if hit is None:
        hit = simulate(unc, ground, None, dt=dt, n_sub=n_sub, label="uncontrolled")
        _UNCONTROLLED_CACHE[key] = hit
        if len(_UNCONTROLLED_CACHE) > 8:
            _UNCONTROLLED_CACHE.popitem(last=False)
    else:
        _UNCONTROLLED_CACHE.move_to_end(key)
    return hit


#: this process's normalisers (an alias of :data:`.normaliser_cache._MEMORY`)
_PEAKS_CACHE = _NORMALISER_MEMORY


def uncontrolled_peaks(model: BuildingModel, grounds: list[np.ndarray], cache_keys: list | None = None,
                       *, dt: float = DT, n_sub: int = N_SUB, disk: bool = True) -> list:
    """Peaks of the no-device response (the J normalisers, SPEC §6) for several excitations.

    Looked up by content in memory, the shipped table and the disk cache
    (:mod:`.normaliser_cache`); missing ones are simulated together, one lane each, and
    reduced from their histories (``response_peaks``). ``cache_keys`` is accepted for
    compatibility and not used (entries are keyed by the building's fields and the
    samples); ``disk=False`` skips the disk cache (a plant drawn per episode).
    """
    from ..criteria.indices import response_peaks

    def compute(unc: BuildingModel, gs: list[np.ndarray], progress) -> list:
        return [response_peaks(h) for h in simulate_batch(unc, gs, None, dt=dt, n_sub=n_sub)]

    return cached_peaks(model, grounds, compute, dt=dt, n_sub=n_sub, method="history", disk=disk)
