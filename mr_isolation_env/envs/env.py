"""``MRBaseIsolation-v0``: the Gymnasium environment (SPEC §7).

The env orchestrates the Gymnasium-free parts: it owns the RNG and the episode,
picks a record, asks the :class:`~mr_isolation_env.sim.simulation.Simulator` to step,
builds the observation with :class:`~mr_isolation_env.plant.observation.Sensors` and the
reward from the running criteria (:mod:`mr_isolation_env.criteria.running`, the same pass
that accumulates the episode's J1–J9), so reward and reported J cannot drift apart.

Episode: one record (both horizontal components, one orientation) from t = 0 to its
end, one step per 0.005 s; truncated at the record's end (``end_of_record="terminate"``:
terminated there). Terminated only when the
isolator displacement at a monitored point exceeds ``stroke_limit`` (m; default 3.0 m,
far beyond any benchmark case — a guard for scaled records; ``None`` disables it).

Action: Box(0, 1, (16,)) normalised command voltages (×10 V), x-devices 1–8 then
y-devices 1–8; finite out-of-range values are clipped (the driver saturates).

Reward (``reward="objective"``, the default): r_t = −(W(t) − W(t−1)) with
W(t) = Σ_j w_j J_j(t) the weighted J of the episode so far
(:mod:`mr_isolation_env.criteria.objective`), so the undiscounted return of a full
episode is exactly −Σ_j w_j J_j, the benchmark's objective. ``reward_shaping`` = λ ≥ 0
adds the dense per-step terms −λ Σ_j w_j s_j q_j(t) (the nine integrands of
:data:`~mr_isolation_env.criteria.indices.TERM_NAMES`, each scaled so its episode sum is of
the order of its J). ``reward="instantaneous"`` is the plain −Σ_j w_j q_j(t) of SPEC §7.
Everything is normalised by the uncontrolled response of the same record (simulated
once, cached). Default weights (:data:`DEFAULT_REWARD_WEIGHTS`): 1/7 on J1–J5, J7, J8 and
0 on J6, J9 (J6 and J9 describe the devices, not the building).
"""

from __future__ import annotations

import copy
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..sim.arena import Arena
from ..plant.building import resolve_superstructure
from ..criteria.indices import J_NAMES, TERM_NAMES, terms_by_name
from ..plant.damper import DEFAULT_ETA, DamperParameters
from ..ground_motions import ORIENTATIONS, get_record, load_suites
from ..ground_motions.record import checked_components
from ..plant.model import N_DEVICES, BuildingModel, ControlModel
from ..plant.observation import (OBS_BOUND, PLANT_FIELDS, STATE_FIELDS, ObservationLayout, Sensors,
                                 fill_plant_fields, source_index)
from ..plant.responses import N_OUTPUTS, ResponseHistory
from ..criteria.objective import (fill_observation, objective_state, running_objective,
                                  shaping_weights, state_codes)
from ..criteria.running import N_ACC, criteria_from_running, normaliser, observe_lanes
from ..sim.simulation import DT, N_SUB, Simulator, uncontrolled_peaks
from ..sim.single_lane import (
    BAD_ACTION,
    BAD_RESPONSE,
    ENV_ARRAYS,
    direct_entry,
    env_step_reward,
    step_index,
)
from ..errors import ActionError, ConfigError
from ..matrix_exp import on_disk
from . import termination
from . import validation as V
from ..sim.actuators import Actuators
from ..plant.faults import get_scenario
from ..plant.uncertainty import PlantDraw, perturbed_building
from ..plant.uncertainty import draw as draw_plant
from ..plant.uncertainty import resolve as resolve_randomise
from ..criteria.indices import absolute_peaks
from ..criteria.running import peaks_from_running

_TRUE = np.ones(1, dtype=np.bool_)
_F32, _F64 = np.dtype(np.float32), np.dtype(np.float64)
_ACTION_SHAPE = (N_DEVICES,)
DEFAULT_REWARD_WEIGHTS = {"J1": 1 / 7, "J2": 1 / 7, "J3": 1 / 7, "J4": 1 / 7, "J5": 1 / 7,
                          "J6": 0.0, "J7": 1 / 7, "J8": 1 / 7, "J9": 0.0}


def default_config() -> dict[str, Any]:
    """The env's configuration keys and defaults (override with ``gym.make(..., config=...)``).

    ``suite``: the suite episodes are drawn from (a name or a list of names, their
    records pooled); ``records``: names to draw from (None = all);
    ``records_dir``: folder with the benchmark's files; ``orientations``: tuple drawn from;
    ``intensity``: scale factor, a number or (low, high) drawn uniformly; ``structure``:
    ``"benchmark"`` (the shipped matrices), ``"published"`` (the reconstruction) or a
    path to a STRUC.mat-layout file; ``bearing_stiffness`` (kN/m), ``bearing_damping``
    (kN·s/m) per bearing; ``eta``: driver lag (1/s); ``n_sub``: sub-steps per 0.005 s;
    ``observation``: field names (see :mod:`mr_isolation_env.plant.observation`); ``sensor_noise``: RMS
    noise-to-signal; ``measurement_delay``: steps; ``reward_weights``: dict J1..J9;
    ``reward``: ``"objective"`` (minus the increment of the weighted running J) or
    ``"instantaneous"`` (minus the weighted per-step terms); ``max_episode_steps``: None or
    N ≥ 1, truncate after N steps with the J so far in ``info["J"]`` (Gymnasium's
    ``TimeLimit`` from ``gym.make(..., max_episode_steps=N)`` is invisible to the env: its
    truncation carries no J); ``reward_shaping``: weight
    λ ≥ 0 of the dense terms added to the objective reward; ``stroke_limit``: m or None;
    ``end_of_record``: ``"truncate"`` (default) or ``"terminate"`` — how the step reaching
    the record's last sample ends the episode (a ``max_episode_steps`` cut always truncates;
    docs/env.md "End of the record").

    The building as built (docs/robustness.md): ``bearing_stiffness``, ``bearing_damping``
    and ``eta`` change the *true plant* the env simulates; ``randomise`` (a preset of
    :data:`~mr_isolation_env.plant.uncertainty.PRESETS` or a dict of half-widths) draws a
    perturbed plant, sensor noise, delay and latency per episode from the env's RNG
    (reported in ``info["plant"]`` at reset); ``faults``: a device-fault scenario of
    :data:`~mr_isolation_env.plant.faults.SCENARIOS`. ``design_model``: ``"nominal"``
    (default: ``env.model``, what model-based controllers are designed on, is the nominal
    building whatever the plant) or ``"oracle"`` (``env.model`` is the true plant,
    re-made at each reset under ``randomise``).
    """
    return {
        "suite": "benchmark", "records": None, "records_dir": None,
        "orientations": ORIENTATIONS, "intensity": 1.0, "structure": "benchmark",
        "bearing_stiffness": None, "bearing_damping": None, "eta": DEFAULT_ETA,
        "n_sub": N_SUB, "observation": ("base_disp", "base_vel", "force"),
        "sensor_noise": 0.0, "measurement_delay": 0,
        "reward_weights": dict(DEFAULT_REWARD_WEIGHTS), "reward": "objective",
        "reward_shaping": 0.0, "stroke_limit": 3.0,
        "randomise": None, "faults": None, "design_model": "nominal",
        "max_episode_steps": None, "end_of_record": "truncate",
    }


REWARD_FORMS = V.REWARD_FORMS
#: attributes of an env that :meth:`MRBaseIsolationEnv._build` does not make (kept when a
#: configured change is taken at the next reset)
_KEPT = frozenset({"config", "render_mode", "_fig", "_pending", "_np_random", "_np_random_seed"})


def reward_kernel_weights(config: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, bool]:
    """(weights of J1..J9, weights the compiled per-step terms carry, objective?) of a
    config; raises ``ValueError`` naming the key on bad values."""
    w = config["reward_weights"]
    if not isinstance(w, dict):
        raise ConfigError(f"reward_weights must be a dict J1..J9 -> weight, got {w!r}", "reward_weights")
    unknown = set(w) - set(J_NAMES)
    if unknown:
        raise ConfigError(f"reward_weights: unknown keys {sorted(map(str, unknown))}; valid: {list(J_NAMES)}",
                          "reward_weights")
    weights = np.array([V.real(w.get(j, 0.0), f"reward_weights[{j!r}]", 0.0, V.MAX_WEIGHT,
                               what="a weight") for j in J_NAMES])
    form = config["reward"]
    if form not in REWARD_FORMS:
        raise ConfigError(f"reward must be one of {REWARD_FORMS}, got {form!r}", "reward")
    lam = config["reward_shaping"]
    lam = V.real(lam, "reward_shaping", 0.0, V.MAX_WEIGHT, what="a weight λ ≥ 0")
    if form == "instantaneous":
        return weights, weights, False
    return weights, shaping_weights(weights, lam), True


class MRBaseIsolationEnv(gym.Env):
    """Semi-active control of the smart base-isolated benchmark building with 16 MR dampers."""

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 20}

    def __init__(self, config: dict[str, Any] | None = None, render_mode: str | None = None,
                 **overrides: Any) -> None:
        self.config = default_config()
        self.configure(config or {})
        self.configure(overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} not in {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self._fig = None
        self._build()
        #: an env built from a later configure(), taken over at the next reset
        self._pending: MRBaseIsolationEnv | None = None

    def _build(self) -> None:
        """Make everything the config decides (plant, simulator, sensors, spaces, arena,
        record pool) from ``self.config``; raises naming the key on a value that cannot be
        built. Used by ``__init__`` and, on a fresh object, by :meth:`configure`."""
        cfg = self.config
        try:
            sup = resolve_superstructure(cfg["structure"])
        except FileNotFoundError as exc:
            raise FileNotFoundError(str(exc) if "structure" in str(exc) else f"structure: {exc}") from None
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"structure: {exc}", "structure") from None
        kwargs = {}
        if cfg["bearing_stiffness"] is not None:
            kwargs["bearing_stiffness"] = float(cfg["bearing_stiffness"])
        if cfg["bearing_damping"] is not None:
            kwargs["bearing_damping"] = float(cfg["bearing_damping"])
        #: the true plant the env simulates (fixed perturbations applied; re-drawn per
        #: episode under ``randomise``) and the nominal building controllers are designed on
        self.building = BuildingModel(superstructure=sup, damper=DamperParameters.thesis(cfg["eta"]),
                                      **kwargs)
        self.nominal_building = BuildingModel(superstructure=sup)
        self._plant0 = self.building
        self._randomise = resolve_randomise(cfg["randomise"])
        self._scenario = get_scenario(cfg["faults"])
        self.plant_draw: PlantDraw | None = None
        self.model = ControlModel.from_building(self._design(), DT)
        try:
            self.simulator = Simulator(self.building, 1, DT, cfg["n_sub"])
        except ValueError as exc:  # e.g. an over-damped isolation mode (the modal kernel needs pairs)
            raise ConfigError(f"bearing_stiffness = {self.building.bearing_stiffness} kN/m with "
                              f"bearing_damping = {self.building.bearing_damping} kN·s/m: {exc}",
                              "bearing_stiffness") from None
        self.actuators: Actuators | None = None if self._scenario is None else Actuators(1, 0, self._scenario, DT)
        #: the whole observation's layout; the sensors and the compiled observer see its
        #: measured fields, the env appends the state fields (plant.observation.STATE_FIELDS)
        self.observation_layout = ObservationLayout(tuple(cfg["observation"]))
        if not self.observation_layout.sensor_fields:
            raise ConfigError("observation needs at least one measured field besides the state "
                              f"fields, got {self.observation_layout.fields}", "observation")
        self.sensors = Sensors(self.observation_layout.sensor_layout, cfg["sensor_noise"],
                               cfg["measurement_delay"])
        self._obs_src = source_index(self.sensors.layout)
        n_obs = self.sensors.layout.size
        self._state_at = ((state_codes(self.observation_layout.state_fields, plant=True),
                           *self.observation_layout.positions())
                          if self.observation_layout.state_fields else None)
        self._plant_fields = any(f in PLANT_FIELDS for f in self.observation_layout.fields)
        # the arrays the fused step (single_lane.env_step) reads and writes, in one buffer
        self._arena = Arena([("acc", (1, N_ACC), np.float64), ("norm", (1, 8), np.float64),
                             ("weights", (9,), np.float64), ("terms", (1, len(TERM_NAMES)), np.float64),
                             ("reward", (1,), np.float64), ("inv_scale", (n_obs,), np.float64),
                             ("obs", (1, n_obs), np.float64), ("scalars", (3,), np.float64),
                             ("objective_weights", (9,), np.float64), ("w_val", (1,), np.float64),
                             ("n_total", (1,), np.float64)])
        assert tuple(name for name, _, _ in self._arena.specs) == ENV_ARRAYS
        ar = self._arena
        # where step's info reads the terms and W(t) in the arena's buffer (plain ints)
        self._terms_at = int(ar.offsets[ENV_ARRAYS.index("terms")])
        self._terms_end = self._terms_at + len(TERM_NAMES)
        self._wval_at = int(ar.offsets[ENV_ARRAYS.index("w_val")])
        self._inv_scale[:] = 1.0 / self.sensors.layout.scale
        self._obs32 = np.zeros(n_obs, dtype=np.float32)
        ar["objective_weights"][:], self._weights[:], self._objective = reward_kernel_weights(cfg)
        ar["scalars"][:] = (DT, OBS_BOUND, float(self._objective))
        self._n_total[0] = 1.0
        self.action_space = spaces.Box(0.0, 1.0, (N_DEVICES,), np.float32)
        n = self.observation_layout.size
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (n,), np.float32)
        self._records = self._suite_records(cfg["suite"])
        self._ground: np.ndarray | None = None
        self._step_sim: Simulator | None = None  # see _prepare_step
        self._k = self._end = 0

    # views of the arena the fused step works on (rebuilt with it on copy/pickle)
    _acc = property(lambda self: self._arena.views["acc"])
    _norm = property(lambda self: self._arena.views["norm"])
    _weights = property(lambda self: self._arena.views["weights"])
    _terms = property(lambda self: self._arena.views["terms"])
    _reward = property(lambda self: self._arena.views["reward"])
    _inv_scale = property(lambda self: self._arena.views["inv_scale"])
    _obs = property(lambda self: self._arena.views["obs"])
    @property
    def objective_weights(self) -> np.ndarray:
        """Weights of J1..J9 in the objective W (9,) (the reward's, see
        :func:`reward_kernel_weights`); a view of the arena the fused step reads, so an
        assignment writes into it."""
        return self._arena.views["objective_weights"]

    @objective_weights.setter
    def objective_weights(self, value) -> None:
        self._arena.views["objective_weights"][:] = value

    _wval = property(lambda self: self._arena.views["w_val"])      # W(t) (1,)
    _n_total = property(lambda self: self._arena.views["n_total"])  # samples of the record (1,)

    def _design(self) -> BuildingModel:
        """The building ``self.model`` is made from (nominal unless ``design_model="oracle"``)."""
        return self.building if self.config["design_model"] == "oracle" else self.nominal_building

    def _draw_plant(self) -> None:
        """A new true plant, sensors and actuators for this episode (``randomise``)."""
        cfg = self.config
        d = draw_plant(self._randomise, self.np_random)
        self.plant_draw = d
        self.building = perturbed_building(self._plant0, d)
        try:
            with on_disk(False):  # this draw's matrices: memory only (mr_isolation_env/matrix_exp.py)
                self.simulator = Simulator(self.building, 1, DT, cfg["n_sub"])
        except ValueError as exc:  # e.g. a drawn plant whose isolation mode is over-damped
            raise ConfigError(f"randomise: the drawn plant {d.as_info()} cannot be simulated: {exc}",
                              "randomise") from None
        self.sensors = Sensors(self.observation_layout.sensor_layout, cfg["sensor_noise"] + d.sensor_noise,
                               cfg["measurement_delay"] + d.measurement_delay)
        self.actuators = Actuators(1, d.latency, self._scenario, DT)
        if cfg["design_model"] == "oracle":
            self.model = ControlModel.from_building(self.building, DT)

    # -- configuration (highway-env style) ---------------------------------------
    def configure(self, config: dict[str, Any]) -> None:
        """Update configuration keys (unknown keys raise, listing the valid ones).

        The same checks as ``gym.make(..., config=...)``: the merged config is checked and,
        on a made env, a new env is built from it aside (every key's own errors, naming
        it); that build is taken over at the next :meth:`reset`, so every stored value
        takes effect there and the running episode goes on unchanged. ``observation`` (it
        fixes ``observation_space``) cannot change after the env is made. A refused
        call changes nothing, the config included (docs/env.md "Changing the config")."""
        if not isinstance(config, dict):
            raise ConfigError(f"config must be a dict of keys, got {config!r}", "config")
        unknown = set(config) - set(self.config)
        if unknown:
            raise ConfigError(f"unknown config key(s) {sorted(map(str, unknown))}; valid: "
                              f"{sorted(self.config)}", str(sorted(map(str, unknown))[0]))
        merged = {**self.config, **copy.deepcopy(config)}
        V.check_config(merged)  # validate all before changing anything (docs/trust.md)
        V.normalise_config(merged)
        if "_arena" in self.__dict__:  # a made env: build the configured one aside
            if tuple(merged["observation"]) != tuple(self.config["observation"]):
                raise ConfigError("observation cannot change after the env is made (it fixes "
                                  f"observation_space, {self.observation_layout.fields}); make a "
                                  "new env: gym.make(..., config={'observation': ...})", "observation")
            probe = object.__new__(type(self))
            probe.config, probe.render_mode = dict(merged), self.render_mode
            probe._build()
            self._pending = probe
        self.config.update(merged)

    def _suite_records(self, suite: str | list[str]):
        records = load_suites(suite, self.config["records_dir"])
        names = self.config["records"]
        if names is not None:
            records = [get_record(n, suite, self.config["records_dir"]) for n in names]
        return list(records)

    # -- Gymnasium API ----------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode. Everything that can fail — the seed and every option, a
        configured change (:meth:`configure`), the record's ground motion, a drawn plant,
        the normaliser — runs before any state changes: on an error the env is exactly
        as before (attributes, RNG state, plant) and its episode goes on."""
        saved = dict(self.__dict__)
        gen = self._np_random
        gen_state = None if gen is None else gen.bit_generator.state
        try:
            pending = getattr(self, "_pending", None)
            if pending is not None:  # configure(): its build takes effect now
                for name, value in vars(pending).items():
                    if name not in _KEPT:
                        setattr(self, name, value)
                self._pending = None
            record, orientation, intensity, ground = self._episode_case(seed, options)
            self.record, self.orientation, self.intensity = record, orientation, intensity
            if self._randomise is not None:
                self._draw_plant()
            # memory, shipped table or disk cache; a plant drawn per episode skips the disk
            unc = uncontrolled_peaks(self.building, [ground], n_sub=self.config["n_sub"],
                                     disk=self._randomise is None)[0]
            norm = normaliser(unc)
            if not (np.all(np.isfinite(norm)) and np.all(norm > 0) and np.all(np.isfinite(1.0 / norm))):
                raise ConfigError(f"record {record.label!r} at intensity {intensity:g}: the uncontrolled "
                                  f"response that normalises the J is {norm.tolist()} (SPEC §6): "
                                  "not positive and finite", "record")
        except BaseException:
            self.__dict__.clear()
            self.__dict__.update(saved)
            if gen is not None:
                gen.bit_generator.state = gen_state
            raise
        self._ground = ground
        self._unc = unc
        self._norm[0] = norm
        self._acc[:] = 0.0
        self._terms[:] = 0.0
        self._reward[:] = 0.0
        n = ground.shape[0]
        limit = self.config["max_episode_steps"]
        self._end = n - 1 if limit is None else min(n - 1, limit)  # last step index
        self._n_total[0] = self._end + 1  # samples of the episode (RMS criteria, SPEC §6)
        self._y = np.zeros((n, N_OUTPUTS))
        self._volt = np.zeros((n, N_DEVICES))
        self._cmd = np.zeros((n, N_DEVICES))
        self._k = 0
        self.simulator.reset()
        self.sensors.reset()
        if self.actuators is not None:
            self.actuators.reset(self.simulator)
        y0 = self.simulator.outputs()
        self._y[0] = y0[0]
        obs = self._with_state(self._observe(y0, 0, _TRUE))
        running_objective(self._acc, self._norm, self._n_total, self.objective_weights, _TRUE,
                          self._wval)
        self._prepare_step()
        info = self._info([0.0] * len(TERM_NAMES))
        if self.plant_draw is not None:
            info["plant"] = self.plant_draw.as_info()
        if self._scenario is not None:
            info["faults"] = self._scenario.describe()
        return obs, info

    def _episode_case(self, seed: Any, options: Any) -> tuple[Any, str, float, np.ndarray]:
        """Check ``seed`` and every option, then seed and draw (record, orientation,
        intensity) and make the ground motion (:func:`checked_components`, naming
        ``record`` or ``records``). Raises :class:`~mr_isolation_env.errors.ConfigError`
        (or the record lookup's ``ValueError``); :meth:`reset` undoes the seeding and the
        draws then."""
        seed = V.check_seed(seed)  # a plain int (Gymnasium refuses NumPy integers) or None
        opts = V.check_options(options)
        rdir = self.config["records_dir"]
        suite = V.suite(opts["suite"]) if "suite" in opts else self.config["suite"]
        record = V.record(opts["record"]) if "record" in opts else None
        if isinstance(record, str):
            record = get_record(record, suite, rdir)
        pool = None
        if record is None:
            pool = self._records if suite == self.config["suite"] else load_suites(suite, rdir)
        orientation = V.orientation(opts["orientation"]) if "orientation" in opts else None
        intensity = V.intensity(opts["intensity"] if "intensity" in opts else self.config["intensity"])
        super().reset(seed=seed)
        rng = self.np_random
        if pool is not None:
            record = pool[int(rng.integers(len(pool)))]
        if orientation is None:
            orients = tuple(self.config["orientations"])
            orientation = orients[int(rng.integers(len(orients)))]
        if isinstance(intensity, tuple):
            intensity = float(rng.uniform(*intensity))
        ground = checked_components(record, orientation, float(intensity), DT,
                                    "record" if "record" in opts else "records")
        return record, orientation, float(intensity), ground

    def _observe(self, yb: np.ndarray, k: int, first: np.ndarray) -> np.ndarray:
        """Fold sample k into the running criteria and build the observation (compiled)."""
        g = self._ground[k:k + 1]
        bad = observe_lanes(yb, g, self.simulator.u, first, _TRUE, self._acc, self._norm,
                            self._weights, DT, self._terms, self._reward, self._obs_src,
                            self._inv_scale, OBS_BOUND, self._obs)
        if bad:
            self.simulator.check_finite()
            raise FloatingPointError(f"non-finite response at t = {k * DT:.3f} s on {self.record.label}")
        if self.sensors.passthrough:
            return self._obs[0].astype(np.float32)
        return self.sensors.postprocess(self._obs[0].copy(), self.np_random)

    def _with_state(self, sensor_obs: np.ndarray) -> np.ndarray:
        """The observation: the measured fields ``sensor_obs`` with the state fields of the
        layout (if any) in their places (:func:`~..criteria.objective.fill_observation`)."""
        if self._state_at is None:
            return sensor_obs
        codes, at_sensor, at_state = self._state_at
        out = np.empty((1, self.observation_layout.size), dtype=np.float32)
        fill_observation(codes, at_sensor, at_state, sensor_obs.reshape(1, -1), self._acc, self._norm,
                         self._n_total, np.array([self._k]), np.array([self._end]), DT,
                         STATE_FIELDS["elapsed_time"][0], OBS_BOUND, out)
        if self._plant_fields:  # the true state and the plant draw (privileged, issue 27)
            fill_plant_fields(self.observation_layout, out, self.simulator.z, self.simulator.w,
                              [self.plant_draw])
        return out[0]

    def step(self, action):
        if self._ground is None:
            raise RuntimeError("call reset() before step()")
        if self._k >= self._end:
            raise RuntimeError("episode has ended (truncated or terminated); call reset()")
        a = action
        # the common case (a float32/float64 C array of 16 commands, as from the action
        # space or a policy) calls the compiled overload directly; anything else goes
        # through coerce_action and numba's dispatch (builtin dtypes are singletons)
        if type(a) is np.ndarray and a.shape == _ACTION_SHAPE and \
                ((dt := a.dtype) is _F32 or dt is _F64) and (fl := a.flags).c_contiguous and fl.writeable:
            step_fn = self._call32 if dt is _F32 else self._call64
        else:
            a = V.coerce_action(action, _ACTION_SHAPE)  # ActionError on complex/str/shape
            step_fn = env_step_reward
        k = self._k
        g = self._ground
        sim = self.simulator
        if self.actuators is not None and not self.actuators.passthrough:
            if not np.all(np.isfinite(a)):
                raise ActionError(f"action has non-finite values at indices {np.flatnonzero(~np.isfinite(a)).tolist()}")
            a = self.actuators.apply(np.clip(a, 0.0, 1.0).reshape(1, N_DEVICES), k, sim)[0]
            step_fn = env_step_reward
        if self._step_sim is not sim:  # the simulator was replaced (reset draws a plant)
            self._prepare_step()
            step_fn = env_step_reward
        if step_fn is None:  # first step of the episode with this action dtype
            step_fn = self._resolve_step(a)
        # one compiled call: plant, outputs, running J, observation, reward (single_lane)
        status, reward, iso = step_fn(*self._step_args, a, g, k, *self._step_tail)
        if status == BAD_ACTION:
            bad = np.flatnonzero(~np.isfinite(a)).tolist()
            raise ActionError(f"action has non-finite values at indices {bad}")
        if status == BAD_RESPONSE:
            sim.check_finite()
            raise FloatingPointError(f"non-finite response at t = {(k + 1) * DT:.3f} s on {self.record.label}")
        self._k = k = k + 1
        if self._passthrough:
            obs = self._obs32.copy()
        else:
            obs = self.sensors.postprocess(self._obs[0].copy(), self.np_random)
        if self._state_at is not None:
            obs = self._with_state(obs)
        limit = self._stroke_limit
        stroke = limit is not None and iso > limit
        ended = (k == self._end) and not stroke
        # the record's last sample (not a max_episode_steps cut) ends as end_of_record says
        record_end = ended and k == self._ground.shape[0] - 1 and self._terminate_at_end
        terminated = stroke or record_end
        truncated = ended and not record_end
        buf = self._arena.buffer
        info = self._info(buf[self._terms_at:self._terms_end].tolist(), buf.item(self._wval_at))
        if terminated or truncated:
            info["J"] = self.episode_criteria()
            info["peaks"] = self.episode_peaks()
            if stroke:
                reward -= self._charge_termination(info, limit)
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    def _charge_termination(self, info: dict[str, Any], limit: float) -> float:
        """The extra cost of a terminated episode (:mod:`.termination`): puts the charged
        J in ``info["J"]`` (the uncharged one in ``info["J_at_termination"]``), the reason
        in ``info["terminated"]``, and returns W_charged − W(t) for the reward."""
        w_now = np.zeros(1)
        running_objective(self._acc, self._norm, self._n_total, self.objective_weights, _TRUE, w_now)
        J = termination.floored(criteria_from_running(
            termination.charged(self._acc, self._n_total)[0], self._unc))
        w_charged = float(np.dot(self.objective_weights, [J[j] for j in J_NAMES]))
        info["J_at_termination"] = info["J"]
        info["J"] = J
        info["terminated"] = info["termination"] = termination.reason(limit)
        self._wval[0] = w_charged
        self._end = self._k  # a terminated episode cannot be stepped on
        info["objective"] = w_charged
        return w_charged - float(w_now[0])

    def _prepare_step(self) -> None:
        """What :meth:`step` reuses through an episode (called at the end of :meth:`reset`):
        the fused kernel's buffers, whether the sensors pass measurements through, the
        record's label. Only whole arrays are held (no views), so copies and pickles of
        the env keep them pointing at their own buffers."""
        sim = self.simulator
        self._step_sim = sim
        index = step_index(sim.state.offsets, sim.constants.offsets, self._arena.offsets,
                           sim._rows_m, self._obs_src)
        self._step_args = (sim.state.buffer, sim.constants.buffer, index, self._arena.buffer)
        self._step_tail = (self._y, self._volt, self._cmd, self._obs32)
        self._passthrough = self.sensors.passthrough
        self._terminate_at_end = self.config["end_of_record"] == "terminate"
        self._stroke_limit = self.config["stroke_limit"]  # m or None; configure(): next reset
        self._label = self.record.label
        self._call32 = self._call64 = None  # see _resolve_step

    def _resolve_step(self, action: np.ndarray):
        """The compiled overload of ``env_step_reward`` for this episode's arrays and an
        ``action`` of this dtype (:func:`..sim.single_lane.direct_entry`), kept for the
        episode's later steps: the arrays stay the same objects, so their types do too."""
        fn = direct_entry(env_step_reward, (*self._step_args, action, self._ground, self._k,
                                            *self._step_tail))
        if action.dtype is _F32:
            self._call32 = fn
        else:
            self._call64 = fn
        return fn

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_call32"] = state["_call64"] = None  # compiled entry points: resolved again
        return state

    def _info(self, terms: list[float], objective: float | None = None) -> dict[str, Any]:
        """``info`` of a step: time (s), record label, orientation, intensity, the dense
        terms q_j(t) by name (:data:`TERM_NAMES`), the weighted running J W(t)
        (``objective``, read from the arena if not given)."""
        return {"time": self._k * DT, "record": self._label, "orientation": self.orientation,
                "intensity": self.intensity, "terms": terms_by_name(terms),
                "objective": float(self._wval[0]) if objective is None else objective}

    # -- results -------------------------------------------------------------
    def history(self) -> ResponseHistory:
        """The episode's response so far (samples 0..k)."""
        n = self._k + 1
        self._cmd[self._k] = self._cmd[max(self._k - 1, 0)]
        return ResponseHistory(y=self._y[:n].copy(), ground=self._ground[:n].copy(), dt=DT,
                               voltage=self._volt[:n].copy(), command=self._cmd[:n].copy(),
                               with_devices=True, label=self.record.label)

    def episode_criteria(self) -> dict[str, float]:
        """J1–J9 of the episode so far against the uncontrolled response (SPEC §6)."""
        return criteria_from_running(self._acc[0], self._unc)

    def objective_state(self) -> np.ndarray:
        """J1(t)..J8(t) (8,) as they enter W(t), float64: the unscaled values of the
        ``objective_peaks`` and ``objective_rms`` fields (:func:`~..criteria.objective.objective_state`)."""
        return objective_state(self._acc, self._norm, self._n_total)[0]

    def episode_peaks(self) -> dict[str, float]:
        """Absolute peaks of the episode so far (base displacement m, drift ratio, floor
        acceleration g; :func:`~mr_isolation_env.criteria.indices.absolute_peaks`)."""
        return absolute_peaks(peaks_from_running(self._acc[0]))

    # -- rendering -------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode")
            return None
        from .rendering import render_plan_view

        self._fig, frame = render_plan_view(self, self._fig)
        if self.render_mode == "human":
            import matplotlib.pyplot as plt

            plt.pause(1e-3)
            return None
        return frame

    def close(self) -> None:
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None
