"""What defines a learned agent: its env, observation, action form and algorithm (one JSON).

An :class:`AgentSpec` is saved beside every trained model (``agent.json``) and is all
:mod:`agents.sb3.loading` needs to rebuild the agent's view of the env, so ``sb3:PATH``
evaluates exactly as trained. Every field is checked on construction; a bad value raises
``ValueError`` naming the field and the valid choices.

Observation (``observation``, the env's fields, see
:mod:`mr_isolation_env.plant.observation`) — the measured signals a real controller has:
``base_disp``, ``base_vel``, ``force`` (the thesis's, default), plus ``ground_acc``,
``floor_acc``, ``stroke``, ``stroke_vel``, ``voltage``. ``features``: ``"lqg"`` appends
the 16 desired device forces of the clipped-optimal LQG regulator, computed from its
steady-state Kalman estimate of the 54-state model (kN / 1000) — a state estimate on
the env's own model. ``frame_stack`` = k keeps the last k agent observations (history).

Action forms (``action``, the maths in :mod:`baselines.forms`), the agent acting in [−1, 1];
``base`` (and ``target``) are policy names (:mod:`mr_isolation_env.policy_names`:
``"hierarchical"``, ``"agent:cmaes"``, ``"sb3:PATH"``, a form name …), resolved and so
checked when the agent's interface is built:

* ``"voltage"``: the 16 commands, v = (a + 1)/2;
* ``"residual"``: v = clip(v_base + residual_scale·a, 0, 1) around ``base``;
* ``"scaled"``: v = v_base·(a + 1)/2 — the agent sets each device's voltage bound under
  the base's command (for clipped-optimal: its V_max per device);
* ``"blend"``: v = (1 − w)·v_base + w·v_target, w = (a + 1)/2 per ``groups``
  (``"direction"``, 2 actions, default; or ``"location"``, 8);
* ``"gains"``: v = clip(g·v_base, 0, 1), g = 1 + gain_range·a per ``groups``
  (``"direction"`` 2, ``"location"`` 8 or ``"device"`` 16);
* ``"modulate"``: the structured law ``base`` (e.g. ``"agent:cmaes"``) with its weights
  θ_f = θ_f0 + modulate_scale·a_f for the features named in ``modulate``.

``action_repeat`` = k holds each action for k control steps (0.005 s each).
``action_smoothing`` = α in [0, 1) filters the agent's action once per agent step,
a_eff = α·a_prev,eff + (1 − α)·a (a new episode starts from its first action), in
training and evaluation alike. ``action_rate_penalty`` = c ≥ 0 (training only, in
:class:`agents.sb3.vec_env.SB3VecEnv`) subtracts c·mean_k((a_t,k − a_t−1,k)²) from each
agent step's reward (the agent's raw actions, clipped to [−1, 1]; none on an
episode's first step).

Issue 27: ``history_lags`` (control steps ≥ 1), ``history_stats`` (``"peak"``, ``"rms"``) and
``previous_action`` append deployable history features (:mod:`agents.history`);
``privileged_critic`` gives PPO, SAC, TD3 (and A2C) a critic that also sees the privileged
fields (:mod:`agents.sb3.privileged`) while the actor sees ``observation`` alone;
``reward_energy`` = λ_E ≥ 0 adds the dense dissipated-energy bonus and
``reward_max_discount`` = γ_max in (0, 1] replaces the peak part of the objective reward by its
max-reward form (:mod:`mr_isolation_env.criteria.reward_forms`, training only).

``env_extra``: further env config keys of the *training* env only, e.g. ``{"n_sub": 2}``
(2 integration sub-steps instead of 4, within SPEC §9: the env is 1.4× faster at 256
lanes, SB3 training ~3 % — docs/speed.md); validation and evaluation run the env at its
defaults.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any

ALGORITHMS = ("ppo", "sac", "td3", "a2c", "recurrent-ppo")
ACTION_FORMS = ("voltage", "residual", "scaled", "blend", "gains", "modulate")
#: the scripted bases of the first agents (any policy name is accepted now)
BASE_POLICIES = ("hierarchical", "clipped-optimal")
#: value groups of the blend and gains forms (baselines.forms.GROUP_SIZES)
FORM_GROUPS = {"blend": ("direction", "location"), "gains": ("direction", "location", "device")}
FEATURES = ("lqg",)
#: the algorithms a privileged critic is built for (agents.sb3.privileged)
PRIVILEGED_ALGORITHMS = ("ppo", "sac", "td3", "a2c")
#: what a privileged critic sees besides the actor's observation (env state fields, all
#: privileged: docs/env.md "State fields")
CRITIC_FIELDS = ("objective_peaks", "objective_rms", "elapsed_fraction", "plant_state", "plant_draw")
#: the training default: never the benchmark's records (SPEC §5)
DEFAULT_TRAIN_SUITES = ("out-of-sample-train",)
DEFAULT_VAL_SUITE = "out-of-sample-val"


@dataclass
class AgentSpec:
    """A learned agent's definition (see module docstring). Units: s, m, kN."""

    algorithm: str = "ppo"
    observation: tuple[str, ...] = ("base_disp", "base_vel", "force")
    features: tuple[str, ...] = ()
    frame_stack: int = 1
    action: str = "voltage"
    base: str | None = None
    residual_scale: float = 0.5
    action_repeat: int = 1
    target: str | None = None
    groups: str | None = None
    gain_range: float = 1.0
    modulate: tuple[str, ...] = ()
    modulate_scale: float = 0.2
    action_smoothing: float = 0.0
    action_rate_penalty: float = 0.0
    history_lags: tuple[int, ...] = ()
    history_stats: tuple[str, ...] = ()
    previous_action: bool = False
    privileged_critic: bool = False
    reward_energy: float = 0.0
    reward_max_discount: float | None = None
    normalize: bool = True
    suites: tuple[str, ...] = DEFAULT_TRAIN_SUITES
    records: tuple[str, ...] | None = None
    val_suite: str | None = DEFAULT_VAL_SUITE
    val_records: tuple[str, ...] | None = None
    intensity: float | tuple[float, float] = 1.0
    reward: str = "objective"
    reward_weights: dict[str, float] | None = None
    reward_shaping: float = 0.0
    sensor_noise: float = 0.0
    measurement_delay: int = 0
    structure: str = "benchmark"
    env_extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.algorithm = str(self.algorithm).lower()
        self.observation = tuple(self.observation)
        self.features = tuple(self.features)
        self.suites = (self.suites,) if isinstance(self.suites, str) else tuple(self.suites)
        if self.records is not None:
            self.records = (self.records,) if isinstance(self.records, str) else tuple(self.records)
        if self.val_records is not None:
            self.val_records = (self.val_records,) if isinstance(self.val_records, str) else tuple(self.val_records)
        if self.val_suite == "benchmark":
            raise ValueError("val_suite: 'benchmark' holds the test records; validate on records "
                             "outside it (e.g. 'out-of-sample-val')")
        if isinstance(self.intensity, list):
            self.intensity = tuple(self.intensity)
        _choice("algorithm", self.algorithm, ALGORITHMS)
        _choice("action", self.action, ACTION_FORMS)
        for f in self.features:
            _choice("features", f, FEATURES)
        self.modulate = (self.modulate,) if isinstance(self.modulate, str) else tuple(self.modulate)
        if self.action == "voltage":
            if self.base is not None:
                raise ValueError("base: the 'voltage' action form has no base controller "
                                 f"(action='voltage', base={self.base!r})")
        else:
            if self.base is None:
                raise ValueError(f"action={self.action!r} needs base: a policy name, e.g. "
                                 f"{', '.join(BASE_POLICIES)} or agent:cmaes")
            _policy_name("base", self.base)
        self._check_form()
        self._check_learning()
        for name in ("frame_stack", "action_repeat"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ValueError(f"{name} must be a whole number ≥ 1, got {v!r}")
        if not (self.residual_scale > 0 and self.residual_scale <= 1):
            raise ValueError(f"residual_scale must be in (0, 1], got {self.residual_scale!r}")
        if not self.suites:
            raise ValueError("suites: at least one training suite")
        if "benchmark" in self.suites:
            raise ValueError("suites: 'benchmark' holds the test records; train on records outside "
                             "it (e.g. 'out-of-sample-train', the FEMA sets)")
        if not (isinstance(self.sensor_noise, (int, float)) and self.sensor_noise >= 0):
            raise ValueError(f"sensor_noise must be ≥ 0, got {self.sensor_noise!r}")
        if not (isinstance(self.measurement_delay, int) and self.measurement_delay >= 0):
            raise ValueError(f"measurement_delay must be a whole number ≥ 0, got {self.measurement_delay!r}")

    def _check_form(self) -> None:
        """The form's own fields: ``target``, ``groups``, ``gain_range``, ``modulate``,
        ``modulate_scale``, ``action_smoothing``, ``action_rate_penalty``."""
        if self.action == "blend":
            if self.target is None:
                raise ValueError("action='blend' needs target: the policy name blended toward (w = 1)")
            _policy_name("target", self.target)
        elif self.target is not None:
            raise ValueError(f"target: only the 'blend' action form has one (action={self.action!r})")
        if self.action in FORM_GROUPS:
            if self.groups is not None:
                _choice("groups", self.groups, FORM_GROUPS[self.action])
        elif self.groups is not None:
            raise ValueError(f"groups: only the 'blend' and 'gains' forms have them (action={self.action!r})")
        if self.action == "modulate":
            from .search.structured import FEATURES

            if not self.modulate:
                raise ValueError(f"action='modulate' needs modulate: feature names, of {', '.join(FEATURES)}")
            for f in self.modulate:
                _choice("modulate", f, FEATURES)
            if len(set(self.modulate)) != len(self.modulate):
                raise ValueError(f"modulate: a feature named twice in {list(self.modulate)}")
        elif self.modulate:
            raise ValueError(f"modulate: only the 'modulate' action form uses it (action={self.action!r})")
        for name, lo, hi, closed in (("gain_range", 0.0, math.inf, False),
                                     ("modulate_scale", 0.0, math.inf, False),
                                     ("action_smoothing", 0.0, 1.0, None),
                                     ("action_rate_penalty", 0.0, math.inf, True)):
            v = getattr(self, name)
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            ok = ok and ((lo <= v < hi) if closed is None else (v >= lo if closed else v > lo))
            if not ok:
                rng = {None: "in [0, 1)", True: "≥ 0", False: "> 0"}[closed]
                raise ValueError(f"{name} must be a finite number {rng}, got {v!r}")

    def _check_learning(self) -> None:
        """The history features, the privileged critic and the reward forms (issue 27)."""
        from mr_isolation_env.plant.observation import check_deployable

        from .history import HISTORY_STATS, MAX_LAG

        self.history_lags = tuple(self.history_lags)
        self.history_stats = (self.history_stats,) if isinstance(self.history_stats, str) \
            else tuple(self.history_stats)
        for lag in self.history_lags:
            if not (isinstance(lag, int) and not isinstance(lag, bool) and 1 <= lag <= MAX_LAG):
                raise ValueError(f"history_lags: each lag a whole number of control steps in "
                                 f"1…{MAX_LAG}, got {lag!r}")
        if len(set(self.history_lags)) != len(self.history_lags):
            raise ValueError(f"history_lags: a lag named twice in {list(self.history_lags)}")
        for s in self.history_stats:
            _choice("history_stats", s, HISTORY_STATS)
        if len(set(self.history_stats)) != len(self.history_stats):
            raise ValueError(f"history_stats: a statistic named twice in {list(self.history_stats)}")
        for name in ("previous_action", "privileged_critic"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be true or false, got {getattr(self, name)!r}")
        if self.privileged_critic:
            if self.algorithm not in PRIVILEGED_ALGORITHMS:
                raise ValueError(f"privileged_critic: for {', '.join(PRIVILEGED_ALGORITHMS)} "
                                 f"(algorithm={self.algorithm!r})")
            check_deployable(self.observation, "the actor of a privileged critic (observation)")
        v = self.reward_energy
        if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and 0 <= v <= 1e6):
            raise ValueError(f"reward_energy must be a finite weight in [0, 1e6], got {v!r}")
        g = self.reward_max_discount
        if g is not None and not (isinstance(g, (int, float)) and not isinstance(g, bool)
                                  and 0 < g <= 1):
            raise ValueError(f"reward_max_discount must be None or in (0, 1], got {g!r}")
        if (v or g is not None) and self.reward != "objective":
            raise ValueError("reward_energy and reward_max_discount modify the 'objective' reward "
                             f"(reward={self.reward!r})")

    @property
    def action_size(self) -> int:
        """The agent's action dimension (the form's ``size``, baselines.forms)."""
        if self.action in FORM_GROUPS:
            return {"direction": 2, "location": 8, "device": 16}[self.groups or "direction"]
        if self.action == "modulate":
            return len(self.modulate)
        return 16

    def policy_names(self) -> tuple[str, ...]:
        """The policies the action form runs over: ``base`` and, for blend, ``target``."""
        return tuple(n for n in (self.base, self.target) if n is not None)

    # -- the env it implies ------------------------------------------------------
    def observation_fields(self) -> tuple[str, ...]:
        """Env observation fields: the agent's, plus what its base controller and features read."""
        from baselines.base import REQUIRED_FIELDS  # what the scripted controllers read

        need = list(self.observation)
        if self.base is not None or self.features:
            need += [f for f in REQUIRED_FIELDS if f not in need]
        return tuple(need)

    def env_config(self, training: bool = True) -> dict[str, Any]:
        """The env config of training (``training=True``: training suites, intensity) or the
        part an evaluation must share (observation, sensors, reward definition). A privileged
        critic's fields (:data:`CRITIC_FIELDS`) are in the training env's
        observation only: a deployed actor needs measurements alone."""
        fields = self.observation_fields()
        if training and self.privileged_critic:
            fields += tuple(f for f in CRITIC_FIELDS if f not in fields)
        cfg: dict[str, Any] = {"observation": fields,
                               "sensor_noise": self.sensor_noise,
                               "measurement_delay": self.measurement_delay}
        if training:
            cfg.update({"suite": list(self.suites), "records": list(self.records) if self.records else None,
                        "intensity": self.intensity, "reward": self.reward,
                        "reward_shaping": self.reward_shaping, "structure": self.structure,
                        **self.env_extra})
            if self.reward_weights is not None:
                cfg["reward_weights"] = dict(self.reward_weights)
        return cfg

    # -- (de)serialisation -------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return json.loads(json.dumps(asdict(self)))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "AgentSpec":
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"agent spec: unknown field(s) {sorted(unknown)}; valid: {sorted(known)}")
        return cls(**data)


def _policy_name(name: str, value: Any) -> None:
    """A policy name's shape (it is resolved, and so fully checked, by the interface)."""
    if not (isinstance(value, str) and value.strip() and "," not in value):
        raise ValueError(f"{name}: a policy name (no commas), e.g. {', '.join(BASE_POLICIES)} "
                         f"or agent:cmaes; got {value!r}")


def _choice(name: str, value: Any, valid: tuple[str, ...]) -> None:
    if value not in valid:
        raise ValueError(f"{name}: {value!r} is not one of {', '.join(valid)}")
