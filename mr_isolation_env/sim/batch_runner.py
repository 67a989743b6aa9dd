"""Many records and policies at once, reduced to J quantities on the fly (no histories).

:func:`run_peaks_batch` is :func:`.simulation.simulate_batch` without the stored response:
each lane's peaks, RMS sums and energies are accumulated by the compiled
:func:`.running_criteria.observe_lanes` (which also builds the observations), so memory
stays O(lanes) however long the records are. The evaluation harness uses it.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ..criteria.indices import ResponsePeaks
from ..policy import closed_loop_block
from ..plant.damper import W_STEP
from ..plant.model import N_DEVICES, BuildingModel
from ..plant.observation import OBS_BOUND, STATE_FIELDS, ObservationLayout, Sensors, source_index
from ..criteria.objective import fill_observation, state_codes
from ..criteria.running import N_ACC, normaliser, observe_lanes, observe_lanes_parallel, peaks_from_running
from .actuators import Actuators
from .kernel import clip_commands
from .open_loop import BLOCK_STEPS, run_open_loop_peaks
from .simulation import DT, N_SUB, Simulator, padded_grounds, policy_commands, report_progress


def run_peaks_batch(model: BuildingModel, grounds: list[np.ndarray],
                    policy: Callable[[np.ndarray], np.ndarray] | None = None, *,
                    sensors: Sensors | None = None, dt: float = DT, n_sub: int = N_SUB,
                    w_step: float = W_STEP, rng: np.random.Generator | None = None,
                    progress: Callable[[int], None] | None = None,
                    actuators: Actuators | None = None,
                    layout: ObservationLayout | None = None,
                    normalisers: list[ResponsePeaks] | None = None) -> list[ResponsePeaks]:
    """Peaks of every lane (one record each) under ``policy(obs (L, n)) -> (L, 16)``, or
    under a compiled policy (:class:`~mr_isolation_env.policy.LaneKernel`, one with
    ``act_into(obs, out)``: its commands are written in place, one compiled call a step).

    ``layout``: the policy's whole observation layout when it holds state fields
    (``elapsed_time``, ``objective_peaks`` …, :data:`..plant.observation.STATE_FIELDS`):
    they are filled in as the env fills them (:func:`..criteria.objective.fill_observation`;
    the record's whole length as N, its last sample as the end), the objective fields
    against ``normalisers`` (each lane's uncontrolled peaks; required for them).

    Same stepping, observation and command conventions as ``simulate_batch``; lanes past
    their record's end are frozen. ``progress(n)`` is called every 500 steps.
    ``actuators``: latency and device faults between the commands and the plant
    (:class:`.actuators.Actuators` for L lanes; None: commands reach the plant as given).

    A policy with a whole-record compiled loop (:func:`~..policy.closed_loop_block`: the
    compiled twins of hierarchical and clipped-optimal) runs through it — the sensors'
    noise and delay and the actuators' latency inside it — unless there are state fields,
    device faults or a simulator off its fast path: the same peaks bit for bit, the same
    normals drawn from ``rng``.
    """
    if (policy is None or not model.with_devices) and (actuators is None or actuators.passthrough):
        # zero commands, nothing observed: the compiled open-loop run, the same peaks bit for bit
        return run_open_loop_peaks(model, grounds, None, dt=dt, n_sub=n_sub, w_step=w_step,
                                   progress=progress)
    G, lengths = padded_grounds(grounds, "run_peaks_batch")
    n_max, L = G.shape[:2]
    sim = Simulator(model, L, dt, n_sub, w_step)
    sensors = sensors or Sensors()
    state = _StateFields(layout, normalisers, lengths) if layout is not None and layout.state_fields else None
    sensors.reset()
    measured = sensors.layout  # the measured fields: what the compiled observer writes
    src = source_index(measured)
    inv_scale = 1.0 / measured.scale
    obs = np.zeros((L, measured.size))
    acc = np.zeros((L, N_ACC))
    norm = np.ones((L, 8))
    terms = np.zeros((L, 9))
    reward = np.zeros(L)
    weights = np.zeros(9)
    cmd = np.zeros((L, N_DEVICES))
    controlled = model.with_devices and policy is not None
    into = getattr(policy, "act_into", None)  # a LaneKernel: commands written in place
    raw = np.zeros((L, N_DEVICES))
    first = np.ones(L, dtype=np.bool_)
    active = np.ones(L, dtype=np.bool_)
    if actuators is not None:
        actuators.reset(sim)
        if actuators.passthrough:
            actuators = None
    block = (closed_loop_block(policy) if controlled and sim.fast and state is None
             and (actuators is None or not actuators.faults) else None)
    if block is not None:
        # the plant, the sensors, the controller and the actuators compiled together,
        # block by block: the same peaks, the same draws from ``rng``
        if sensors.noise > 0.0 and rng is None:
            raise ValueError("sensor noise needs an RNG")
        _closed_loop(block, sim, G, lengths, (src, inv_scale, acc, norm, weights, dt, terms, reward),
                     progress, sensors, 0 if actuators is None else actuators.latency, rng)
        return [peaks_from_running(acc[i]) for i in range(L)]
    for k in range(n_max):
        y = sim.outputs(active)  # a lane past its record's end keeps its last sample
        observe = observe_lanes_parallel if sim.parallel else observe_lanes  # the step's choice
        bad = observe(y, G[k], sim.u, first, active, acc, norm, weights, dt, terms, reward,
                      src, inv_scale, OBS_BOUND, obs)
        if bad:
            sim.check_finite()
            raise FloatingPointError(f"non-finite response at step {k}")
        if k == 0:
            first[:] = False
        if k == n_max - 1:
            break
        if controlled:
            o = obs if sensors.passthrough else sensors.postprocess(obs.copy(), rng)
            o = o.astype(np.float32) if state is None else state.fill(o, acc, k)
            if into is not None:
                into(o, raw)
                if clip_commands(raw, cmd) >= 0:
                    raise ValueError(f"policy returned non-finite commands at step {k}")
            else:
                policy_commands(policy, o, cmd, k)
        np.less(k + 1, lengths, out=active)
        sim.step(cmd if actuators is None else actuators.apply(cmd, k, sim), G[k], G[k + 1], active)
        report_progress(progress, k, n_max)
    return [peaks_from_running(acc[i]) for i in range(L)]


def _closed_loop(block: Callable, sim: Simulator, G: np.ndarray, lengths: np.ndarray, run: tuple,
                 progress: Callable[[int], None] | None, sensors: Sensors, latency: int = 0,
                 rng: np.random.Generator | None = None) -> None:
    """Every lane of ``sim`` through its record by a policy's compiled whole-record loop
    (:func:`~mr_isolation_env.policy.closed_loop_block`), :data:`.open_loop.BLOCK_STEPS`
    steps a call; the errors of the Python loop (the first bad step of any lane).

    ``sensors``' noise and delay and the actuators' ``latency`` (steps) run inside the
    loop (its ``io``). The noise of steps k0 … k1 − 1 is drawn from ``rng`` before their
    block as one (steps, L, n) array: the per-step path draws (L, n) at every step
    k < n_max − 1 (:meth:`~..plant.observation.Sensors.postprocess`), and a Generator fills
    an array in C order, so the normals are the same, in the same order and number."""
    n_max, L = G.shape[:2]
    n_obs = run[0].shape[0]
    lengths = np.asarray(lengths, dtype=np.int64)
    bad_obs = np.full(L, -1, dtype=np.int64)
    bad_cmd = np.full(L, -1, dtype=np.int64)
    noise = float(sensors.noise)
    dbuf = np.zeros((sensors.delay_steps + 1, L, n_obs))
    lbuf = np.zeros((int(latency) + 1, L, N_DEVICES))
    Z = np.zeros((0, L, n_obs))
    for k0 in range(0, n_max, BLOCK_STEPS):
        k1 = min(k0 + BLOCK_STEPS, n_max)
        if noise > 0.0:
            Z = rng.standard_normal((max(min(k1, n_max - 1) - k0, 0), L, n_obs))
        block(sim, G, lengths, 0, L, k0, k1, run, bad_obs, bad_cmd, (noise, Z, dbuf, lbuf))
        k_obs = int(bad_obs[bad_obs >= 0].min()) if np.any(bad_obs >= 0) else n_max
        k_cmd = int(bad_cmd[bad_cmd >= 0].min()) if np.any(bad_cmd >= 0) else n_max
        if k_obs < n_max and k_obs <= k_cmd:
            sim.check_finite()
            raise FloatingPointError(f"non-finite response at step {k_obs}")
        if k_cmd < n_max:
            raise ValueError(f"policy returned non-finite commands at step {k_cmd}")
        if progress is not None and min(k1, n_max - 1) > k0:
            progress(min(k1, n_max - 1) - k0)


class _StateFields:
    """The state fields of a whole observation ``layout`` for :func:`run_peaks_batch`."""

    def __init__(self, layout: ObservationLayout, normalisers: list[ResponsePeaks] | None,
                 lengths: np.ndarray) -> None:
        if any(f.startswith("objective_") for f in layout.state_fields) and normalisers is None:
            raise ValueError(f"the observation's fields {layout.state_fields} need the lanes' "
                             "uncontrolled peaks (normalisers=)")
        self.codes = state_codes(layout.state_fields)
        self.at_sensor, self.at_state = layout.positions()
        L = len(lengths)
        self.norm = (np.array([normaliser(u) for u in normalisers]) if normalisers is not None
                     else np.ones((L, 8)))
        self.n_total = np.asarray(lengths, dtype=float)
        self.end = np.asarray(lengths, dtype=np.int64) - 1
        self.out = np.empty((L, layout.size), dtype=np.float32)
        self.k = np.zeros(L, dtype=np.int64)

    def fill(self, sensor_obs: np.ndarray, acc: np.ndarray, k: int) -> np.ndarray:
        """The whole observation (L, n) float32 at sample ``k`` (a fresh array)."""
        self.k[:] = np.minimum(k, self.end)  # a lane past its record's end stays at its end
        fill_observation(self.codes, self.at_sensor, self.at_state, sensor_obs, acc, self.norm,
                         self.n_total, self.k, self.end, DT, STATE_FIELDS["elapsed_time"][0],
                         OBS_BOUND, self.out)
        return self.out.copy()


def uncontrolled_running_peaks(model: BuildingModel, grounds: list[np.ndarray], *, dt: float = DT,
                               n_sub: int = N_SUB, disk: bool = True,
                               progress: Callable[[int], None] | None = None) -> list[ResponsePeaks]:
    """The J normalisers (SPEC §6) as the evaluation computes them: the uncontrolled
    ``model``'s peaks for each ground from the running criteria (:func:`run_peaks_batch`),
    looked up in memory, the shipped table and the disk cache first (:mod:`.normaliser_cache`).
    """
    from .normaliser_cache import cached_peaks

    def compute(unc: BuildingModel, gs: list[np.ndarray], prog) -> list[ResponsePeaks]:
        return run_peaks_batch(unc, gs, None, dt=dt, n_sub=n_sub, progress=prog)

    return cached_peaks(model, grounds, compute, dt=dt, n_sub=n_sub, method="running", disk=disk,
                        progress=progress)
