"""A native Gymnasium vector env: N buildings stepped together by the batched kernel.

``gym.make_vec("MRBaseIsolation-v0", num_envs=256, vectorization_mode="vector_entry_point")``
builds it. Each lane is one episode of :class:`~.env.MRBaseIsolationEnv` (same config keys,
observation, action, reward and J), but all lanes advance in one call of the parallel
modal kernel, and the J1–J9 of each episode are accumulated on the fly (no histories).

Autoreset: ``metadata["autoreset_mode"]`` is ``NEXT_STEP`` by default (Gymnasium's
convention: the step after an episode ends returns the first observation of the next one,
with zero reward, and ignores that lane's action); ``SAME_STEP`` (the reset observation is
returned at once, the last one in ``info["final_obs"]``) and ``DISABLED`` are available.

Info: ``time``, ``record``, ``orientation``, ``intensity`` and the nine reward terms
(``q1_base_shear`` …) per lane; ``J1`` … ``J9`` where an episode ended (masks ``_J1`` …).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..criteria.indices import J_NAMES, TERM_NAMES
from .env import MRBaseIsolationEnv
from ..ground_motions import get_record, load_suites
from ..sim.kernel import clip_commands
from ..plant.model import N_DEVICES
from ..plant.observation import OBS_BOUND, source_index
from ..criteria.objective import running_objective
from ..criteria.running import N_ACC, criteria_from_running, normaliser, observe_kernel
from ..sim.simulation import DT, Simulator, uncontrolled_peaks


class MRBaseIsolationVectorEnv(VectorEnv):
    """``num_envs`` lanes of the MR base-isolation env (see module docstring)."""

    def __init__(self, num_envs: int = 1, config: dict[str, Any] | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 render_mode: str | None = None, **overrides: Any) -> None:
        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be a whole number ≥ 1, got {num_envs}")
        mode = AutoresetMode(autoreset_mode)
        self.metadata = {"autoreset_mode": mode, "render_modes": []}
        self.render_mode = None
        self.num_envs = L = int(num_envs)
        self.template = MRBaseIsolationEnv(config, **overrides)
        t = self.template
        self.config = t.config
        self.model = t.model
        self.building = t.building
        self.observation_layout = t.observation_layout
        self.single_observation_space = t.observation_space
        self.single_action_space = t.action_space
        self.observation_space = batch_space(t.observation_space, L)
        self.action_space = batch_space(t.action_space, L)
        self.simulator = Simulator(t.building, L, DT, self.config["n_sub"])
        self.sensors = t.sensors
        self._weights = t._weights
        self.objective_weights, self._objective = t.objective_weights, t._objective
        self._wval = np.zeros(L)
        self._records = t._records
        self._orients = tuple(self.config["orientations"])
        self._bank: dict[tuple[str, str], tuple[int, int]] = {}
        self._ground = np.zeros((0, 2))
        self._norm1: dict[tuple[str, str], np.ndarray] = {}
        self._off = np.zeros(L, dtype=np.int64)
        self._len = np.zeros(L, dtype=np.int64)
        self._k = np.zeros(L, dtype=np.int64)
        self._scale = np.ones(L)
        self._case: list = [None] * L
        self._labels = np.empty(L, dtype=object)
        self._orientations = np.empty(L, dtype=object)
        self._obs_src = source_index(t.observation_layout)
        self._inv_scale = 1.0 / t.observation_layout.scale
        self._obs = np.zeros((L, t.observation_layout.size))
        self._cmd = np.zeros((L, N_DEVICES))
        self._norm = np.ones((L, 8))
        self._acc = np.zeros((L, N_ACC))
        self._terms = np.zeros((L, len(TERM_NAMES)))
        self._reward = np.zeros(L)
        self._needs_reset = np.zeros(L, dtype=bool)
        self._all = np.ones(L, dtype=np.bool_)
        self._np_random, _ = seeding.np_random(None)
        self._started = False

    # -- episodes -------------------------------------------------------------
    def _ground_of(self, record, orientation: str) -> tuple[int, int]:
        key = (record.label + "|" + str(record.source), orientation)
        if key not in self._bank:
            g = np.asarray(record.components(orientation, 1.0, DT))
            self._bank[key] = (len(self._ground), len(g))
            self._ground = np.ascontiguousarray(np.vstack([self._ground, g]))
        return self._bank[key]

    def _choose(self, lanes: np.ndarray, options: dict[str, Any]) -> None:
        """Draw (or take from ``options``) record, orientation and intensity for ``lanes``.

        ``record`` and ``orientation`` may be one value or a list with one per lane;
        ``intensity`` a number, a (low, high) pair drawn uniformly, or a NumPy array per lane.
        """
        def per_lane(name, lane):
            v = options.get(name)
            per = (np.ndarray,) if name == "intensity" else (list, np.ndarray)
            return v[lane] if isinstance(v, per) else v

        suite = options.get("suite", self.config["suite"])
        pool = self._records if suite == self.config["suite"] else load_suites(suite, self.config["records_dir"])
        chosen = []
        for lane in np.flatnonzero(lanes):
            rec = per_lane("record", lane)
            if rec is None:
                record = pool[int(self._np_random.integers(len(pool)))]
            else:
                record = rec if hasattr(rec, "components") else get_record(rec, suite, self.config["records_dir"])
            orientation = per_lane("orientation", lane) or self._orients[int(self._np_random.integers(len(self._orients)))]
            intensity = per_lane("intensity", lane)
            if intensity is None:
                intensity = self.config["intensity"]
            if isinstance(intensity, (tuple, list)):
                lo, hi = map(float, intensity)
                intensity = float(self._np_random.uniform(lo, hi))
            intensity = float(intensity)
            if not (np.isfinite(intensity) and intensity > 0):
                raise ValueError(f"intensity must be finite and > 0, got {intensity}")
            off, n = self._ground_of(record, orientation)
            self._off[lane], self._len[lane], self._scale[lane] = off, n, intensity
            self._case[lane] = (record, orientation, intensity)
            self._labels[lane] = record.label
            self._orientations[lane] = orientation
            chosen.append((lane, record, orientation, off, n))
        missing = [(r, o, off, n) for _, r, o, off, n in chosen if (r.label + str(r.source), o) not in self._norm1]
        if missing:
            peaks = uncontrolled_peaks(self.building, [self._ground[off:off + n] for _, _, off, n in missing],
                                       [(r.label, r.source, o, 1.0) for r, o, _, _ in missing],
                                       n_sub=self.config["n_sub"])
            for (r, o, _, _), p in zip(missing, peaks):
                self._norm1[(r.label + str(r.source), o)] = normaliser(p)
        for lane, r, o, _, _ in chosen:
            s = self._scale[lane]
            self._norm[lane] = self._norm1[(r.label + str(r.source), o)] * np.array([s] * 7 + [s * s])

    def warm_normalisers(self, chunk: int = 8) -> int:
        """Simulate the uncontrolled building once for every (record, orientation) of the
        configured pool, ``chunk`` lanes per batch, before training draws them one by one
        (the same cached values a lazy draw computes). Returns the number of cases."""
        cases = [(r, o) for r in self._records for o in self._orients
                 if (r.label + str(r.source), o) not in self._norm1]
        for i in range(0, len(cases), chunk):
            part = cases[i:i + chunk]
            spans = [self._ground_of(r, o) for r, o in part]
            peaks = uncontrolled_peaks(self.building, [self._ground[off:off + n] for off, n in spans],
                                       [(r.label, r.source, o, 1.0) for r, o in part],
                                       n_sub=self.config["n_sub"])
            for (r, o), pk in zip(part, peaks):
                self._norm1[(r.label + str(r.source), o)] = normaliser(pk)
        return len(cases)

    def _restart(self, lanes: np.ndarray, options: dict[str, Any]) -> None:
        """Start new episodes in ``lanes`` (bool mask): state at rest, k = 0, accumulators."""
        self._choose(lanes, options)
        self.simulator.reset(lanes)
        self._k[lanes] = 0

    def _ag(self, offset: int = 0) -> np.ndarray:
        idx = self._off + np.minimum(self._k + offset, self._len - 1)
        return self._ground[idx] * self._scale[:, None]

    def reset(self, *, seed: int | list | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self._np_random, _ = seeding.np_random(seed if isinstance(seed, int) else int(seed[0]))
        options = dict(options or {})
        mask = np.asarray(options.pop("reset_mask", self._all), dtype=bool)
        if mask.shape != (self.num_envs,):
            raise ValueError(f"reset_mask must have shape ({self.num_envs},), got {mask.shape}")
        unknown = set(options) - {"record", "orientation", "intensity", "suite"}
        if unknown:
            raise ValueError(f"reset options: unknown {sorted(unknown)}; valid: record, orientation, "
                             "intensity, suite, reset_mask")
        if not self._started:
            mask = self._all.copy()
            self._started = True
        self._restart(mask, options)
        self._needs_reset[mask] = False
        if mask.all():
            self.sensors.reset()
        obs = self._observe(mask, mask, restart=mask)
        self._update_objective(mask)
        return obs, self._infos(None)

    def _update_objective(self, lanes: np.ndarray) -> np.ndarray:
        """W(t) of ``lanes`` from their accumulators (:mod:`~mr_isolation_env.criteria.objective`);
        returns the increment W(t) − W(t−1) of every lane (0 outside ``lanes``)."""
        before = self._wval.copy()
        running_objective(self._acc, self._norm, self._len.astype(np.float64), self.objective_weights,
                          lanes, self._wval)
        return self._wval - before

    def _observe(self, first: np.ndarray, active: np.ndarray, restart: np.ndarray | None = None,
                 post: bool = True) -> np.ndarray:
        """Outputs → running criteria and reward terms → scaled observations (compiled)."""
        y = self.simulator.outputs()
        self._y = y
        # serial or parallel as the simulator chose for this step (compiled.ParallelChooser)
        kernel = observe_kernel(self.num_envs, self.simulator.parallel)
        bad = kernel(y, self._ag(), self.simulator.u, first, active, self._acc, self._norm,
                     self._weights, DT, self._terms, self._reward, self._obs_src,
                     self._inv_scale, OBS_BOUND, self._obs)
        if bad:
            self.simulator.check_finite()
            raise FloatingPointError("non-finite response in lane(s) "
                                     f"{np.flatnonzero(~np.isfinite(y).all(axis=1)).tolist()}")
        if not post or self.sensors.passthrough:
            return self._obs.astype(np.float32)
        return self.sensors.postprocess(self._obs.copy(), self._np_random, restart)

    def step(self, actions):
        a = np.ascontiguousarray(actions, dtype=np.float64)
        L = self.num_envs
        if a.shape != (L, N_DEVICES):
            raise ValueError(f"actions must have shape ({L}, {N_DEVICES}), got {a.shape}")
        cmd = self._cmd
        if clip_commands(a, cmd) >= 0:
            bad = ~np.isfinite(a)
            raise ValueError("actions have non-finite values at (lane, device) "
                             f"{np.argwhere(bad).tolist()[:8]}")
        mode = self.metadata["autoreset_mode"]
        restart = self._needs_reset.copy() if mode == AutoresetMode.NEXT_STEP else np.zeros(L, bool)
        if restart.any():
            self._restart(restart, {})
            self._needs_reset[restart] = False
        stepping = ~restart
        if mode == AutoresetMode.DISABLED and np.any(self._k >= self._len - 1):
            raise RuntimeError("an episode has ended: reset it with reset(options={'reset_mask': …})")
        self.simulator.step(cmd, self._ag(0), self._ag(1), stepping)
        self._k[stepping] += 1
        obs = self._observe(restart, self._all, restart=restart)
        reward = self._reward.copy()
        if self._objective:
            reward -= self._update_objective(self._all)
        reward = np.where(restart, 0.0, reward)
        limit = self.config["stroke_limit"]
        peak_iso = self._terms[:, 2] * self._norm[:, 2]  # max_i ‖d_i‖ of this step (m)
        terminated = stepping & (limit is not None) & (peak_iso > (limit or 0))
        truncated = stepping & (self._k >= self._len - 1) & ~terminated
        done = terminated | truncated
        infos = self._infos(done)
        if done.any():
            if mode == AutoresetMode.NEXT_STEP:
                self._needs_reset |= done
            elif mode == AutoresetMode.SAME_STEP:
                infos["final_obs"] = obs.copy()
                infos["_final_obs"] = done.copy()
                self._restart(done, {})
                fresh = self._observe(done, done, post=False)
                self._update_objective(done)
                obs[done] = fresh[done]
                if self.sensors.delay_steps and self.sensors._buf is not None:
                    self.sensors._buf[:, done] = fresh[done]
        return obs, reward, terminated, truncated, infos

    def _infos(self, done: np.ndarray | None) -> dict[str, Any]:
        L = self.num_envs
        ones = np.ones(L, dtype=bool)
        info: dict[str, Any] = {"time": self._k * DT, "_time": ones,
                                "record": self._labels.copy(), "_record": ones,
                                "orientation": self._orientations.copy(),
                                "_orientation": ones,
                                "intensity": self._scale.copy(), "_intensity": ones}
        for j, name in enumerate(TERM_NAMES):
            info[name] = self._terms[:, j].copy()
            info["_" + name] = ones
        if done is not None and done.any():
            J = np.full((L, 9), np.nan)
            for lane in np.flatnonzero(done):
                r, o, s = self._case[lane]
                unc = self._unc_peaks(lane)
                J[lane] = list(criteria_from_running(self._acc[lane], unc).values())
            for j, name in enumerate(J_NAMES):
                info[name] = J[:, j]
                info["_" + name] = done.copy()
        return info

    def _unc_peaks(self, lane: int):
        from ..criteria.indices import ResponsePeaks

        n = self._norm[lane]
        return ResponsePeaks(V0=n[0], V1=n[1], iso=n[2], drift=n[3], acc=n[4], iso_rms=n[5],
                             acc_rms=n[6], device_force=0.0, device_energy=0.0, input_energy=n[7])

    def close_extras(self, **kwargs: Any) -> None:
        self.template.close()
