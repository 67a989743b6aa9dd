"""A small structured semi-active controller whose gains are found by direct policy search
(:mod:`agents.search.cmaes`, CMA-ES on the episode J).

Every control instant each device i (x-devices 1–8, then y-devices 1–8, SPEC §1.3) gets

    v_i = clip( Σ_f θ_f · φ_f,i , 0, 1 )                                           (S1)

a linear combination of a few physically scaled, reflection-even features φ_f,i of the
measurements the env exposes by default (base displacement and velocity, device forces;
SPEC §7), with one weight θ_f per feature shared by all 16 devices and both directions
(the two orientations of a record swap the axes, so the law is the same along x and y).
With d_i, ḋ_i the device's stroke and stroke velocity (m, m/s; d = P u_b), F_i its
measured force on the base (kN), v_a,i the *absolute* velocity of the base at the
device's location along its axis (m/s, from :class:`AbsoluteVelocityObserver`), f_c,i
the LQG desired force of the clipped-optimal design (kN; :func:`baselines.design_lqg`
with the weights in ``params["lqg"]``) and the scales d_s (m), v_s (m/s), F_s (kN):

==================  ===================================================================
feature             φ_f,i
==================  ===================================================================
``bias``            1
``stroke``          |d_i| / d_s
``velocity``        |ḋ_i| / v_s
``away``            sgn(d_i ḋ_i)       (+1 moving away from the centre, −1 returning)
``away_stroke``     sgn(d_i ḋ_i) · |d_i| / d_s
``sky``             H(−F_i · v_a,i)    (the device's force opposes the absolute velocity:
                                        the skyhook condition of thesis eq. 4.3)
``sky_velocity``    H(−F_i · v_a,i) · |v_a,i| / v_s
``abs_velocity``    |v_a,i| / v_s
``force``           |F_i| / F_s
``lqg``             H((f_c,i − F_i) · F_i)   (the clipped-optimal switch, Dyke et al. 1996)
``lqg_force``       H((f_c,i − F_i) · F_i) · min(|f_c,i| / F_s, 3)
``hier``            the hierarchical controller's command (thesis ch. 4, SPEC §4) with
                    ζ = ``params["zeta_kn"]`` and the estimated absolute velocity
``elapsed``         min(t / 30 s, 1), t the time since the law's reset (its own clock: the
                    env's measurable ``elapsed_time`` field, clipped at 1; issue 18)
``peak_stroke``     |d_i| / max(p_i, d_s), p_i the running peak of |d_i| since the reset
                    (the law's own record of its measurements): near 1 when the stroke
                    approaches the largest it has been, the quantity J3 scores
==================  ===================================================================

H is the Heaviside step (H(0) = 0). θ = 1 on ``hier`` and 0 elsewhere is the hierarchical
controller (velocity source "estimated"); θ = 1 on ``lqg`` is clipped-optimal; θ = 1 on
``bias`` is passive-on. Features with weight 0 in every member are not computed.

The policy reads ``env.unwrapped.model`` and ``env.unwrapped.observation_layout`` only.
A *population* of parameter vectors can run in one batch (:meth:`StructuredPolicy.population`):
lanes are member-major, lanes [m·n, (m+1)·n) use member m's weights.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from baselines.base import MeasuredPolicy, shaped_like
from baselines.clipped_optimal import design_lqg
from baselines.hierarchical import DEFAULT_LEAK_TIME_S, DEFAULT_ZETA_KN, AbsoluteVelocityObserver, hierarchical_commands
from mr_isolation_env.plant.model import ControlModel
from mr_isolation_env.plant.observation import ObservationLayout

from .structured_lanes import StructuredLanes

#: feature names in the order of the weight vector θ (see the module docstring)
FEATURES: tuple[str, ...] = ("bias", "stroke", "velocity", "away", "away_stroke", "sky",
                             "sky_velocity", "abs_velocity", "force", "lqg", "lqg_force", "hier",
                             "elapsed", "peak_stroke")
#: the time scale of the ``elapsed`` feature (s): the env's ``elapsed_time`` field's
ELAPSED_SCALE_S = 30.0
#: feature scales: stroke d_s (m), velocity v_s (m/s), force F_s (kN)
DEFAULT_SCALES: dict[str, float] = {"stroke_m": 0.3, "velocity_m_s": 0.5, "force_kn": 1000.0}
#: LQG design of the ``lqg`` features (arguments of baselines.design_lqg; SI: m, -, kN, m/s²)
DEFAULT_LQG: dict[str, Any] = {"d_ref": 0.15, "drift_ref": 0.01, "force_ref": 1000.0,
                               "ground_rms": 3.0, "noise_rms": [1e-3, 1e-4, 1e-2, 1e-3]}
#: ζ (kN) of the ``hier`` feature and the observer's drift time constant (s): the
#: hierarchical controller's (baselines.hierarchical.DEFAULT_ZETA_KN, DEFAULT_LEAK_TIME_S)
#: observation fields the policy needs (the env's defaults)
OBSERVATION_FIELDS: tuple[str, ...] = ("base_disp", "base_vel", "force")
_LQG_CAP = 3.0


def _finite(name: str, value: Any) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return x


def _positive(name: str, value: Any) -> float:
    x = _finite(name, value)
    if x <= 0:
        raise ValueError(f"{name} must be positive, got {value!r}")
    return x


def default_params(weights: Mapping[str, float] | None = None) -> dict[str, Any]:
    """A complete parameter dict: the given feature weights (others 0) and the defaults."""
    return {"weights": {f: float((weights or {}).get(f, 0.0)) for f in FEATURES},
            "scales": dict(DEFAULT_SCALES), "lqg": dict(DEFAULT_LQG),
            "zeta_kn": DEFAULT_ZETA_KN, "leak_time_s": DEFAULT_LEAK_TIME_S}


def validate_params(params: Mapping[str, Any]) -> dict[str, Any]:
    """Check a parameter dict and fill in defaults; ``ValueError`` names what is wrong.

    Keys: ``weights`` ({feature: θ}, unknown features rejected, missing ones 0),
    ``scales`` (``stroke_m`` m, ``velocity_m_s`` m/s, ``force_kn`` kN; positive),
    ``lqg`` (keyword arguments of :func:`baselines.design_lqg`), ``zeta_kn`` (kN > 0),
    ``leak_time_s`` (s ≥ 0).
    """
    if not isinstance(params, Mapping):
        raise ValueError(f"params must be a mapping, got {type(params).__name__}")
    unknown = set(params) - {"weights", "scales", "lqg", "zeta_kn", "leak_time_s"}
    if unknown:
        raise ValueError(f"unknown parameter key(s) {sorted(unknown)}; valid: weights, scales, "
                         "lqg, zeta_kn, leak_time_s")
    w = params.get("weights", {})
    if not isinstance(w, Mapping):
        raise ValueError("params['weights'] must map feature names to numbers")
    bad = [k for k in w if k not in FEATURES]
    if bad:
        raise ValueError(f"unknown feature(s) {bad}; valid: {', '.join(FEATURES)}")
    out = default_params({k: _finite(f"weights[{k!r}]", v) for k, v in w.items()})
    sc = params.get("scales", {})
    bad = [k for k in sc if k not in DEFAULT_SCALES]
    if bad:
        raise ValueError(f"unknown scale(s) {bad}; valid: {', '.join(DEFAULT_SCALES)}")
    out["scales"].update({k: _positive(f"scales[{k!r}]", v) for k, v in sc.items()})
    lqg = dict(params.get("lqg", {}))
    bad = [k for k in lqg if k not in DEFAULT_LQG]
    if bad:
        raise ValueError(f"unknown lqg setting(s) {bad}; valid: {', '.join(DEFAULT_LQG)}")
    for k, v in lqg.items():
        if k == "noise_rms":
            if len(v) != 4:
                raise ValueError(f"lqg['noise_rms'] needs 4 entries (m, rad, m/s, rad/s), got {v!r}")
            out["lqg"][k] = [_positive(f"lqg['noise_rms'][{i}]", x) for i, x in enumerate(v)]
        else:
            out["lqg"][k] = _positive(f"lqg[{k!r}]", v)
    out["zeta_kn"] = _positive("zeta_kn", params.get("zeta_kn", DEFAULT_ZETA_KN))
    lt = _finite("leak_time_s", params.get("leak_time_s", DEFAULT_LEAK_TIME_S))
    if lt < 0:
        raise ValueError(f"leak_time_s must be ≥ 0 s (0: no leak), got {lt}")
    out["leak_time_s"] = lt
    return out


class StructuredPolicy(MeasuredPolicy):
    """The law (S1) with one parameter dict, or a population of weight vectors.

    ``params``: see :func:`validate_params`. ``thetas`` (M, len(FEATURES)), if given,
    replaces ``params["weights"]`` by M members evaluated in one batch (member-major
    lanes; the other settings are shared).
    """

    name = "structured"
    #: the weights' names, in θ's order (the hook of baselines.forms.Modulate)
    feature_names = FEATURES
    #: the ``elapsed`` feature's time scale (s) and the cap of ``lqg_force``
    elapsed_scale_s = ELAPSED_SCALE_S
    lqg_cap = _LQG_CAP

    def __init__(self, model: ControlModel, layout: ObservationLayout,
                 params: Mapping[str, Any] | None = None, thetas: np.ndarray | None = None) -> None:
        super().__init__(model, layout)
        self.params = validate_params(params or {})
        if thetas is None:
            thetas = np.array([[self.params["weights"][f] for f in FEATURES]])
        thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
        if thetas.shape[1] != len(FEATURES) or not np.all(np.isfinite(thetas)):
            raise ValueError(f"thetas must be finite, shape (M, {len(FEATURES)}), got {thetas.shape}")
        self.thetas = thetas
        used = np.any(thetas != 0.0, axis=0)
        self._used = {f: bool(u) for f, u in zip(FEATURES, used)}
        sc = self.params["scales"]
        self._ds, self._vs, self._fs = sc["stroke_m"], sc["velocity_m_s"], sc["force_kn"]
        self._dt = float(model.dt)  # s, one control step
        self._observer = self._lqg = None
        self._build_estimators()
        self.reset(self.n_members)

    def _build_estimators(self) -> None:
        """The observer (absolute velocity) and LQG estimator the used features need."""
        need_va = any(self._used[f] for f in ("sky", "sky_velocity", "abs_velocity", "hier"))
        if need_va and self._observer is None:
            self._observer = AbsoluteVelocityObserver(self.model, self.params["leak_time_s"])
        if (self._used["lqg"] or self._used["lqg_force"]) and self._lqg is None:
            kw = dict(self.params["lqg"])
            kw["noise_rms"] = tuple(kw["noise_rms"])
            self._lqg = design_lqg(self.model, **kw)

    def require_features(self, names: Sequence[str]) -> None:
        """Compute the features ``names`` every step even where their weight is 0 (for weight
        offsets, :meth:`combine`); restarts the estimators (call before the first step)."""
        bad = [f for f in names if f not in FEATURES]
        if bad:
            raise ValueError(f"unknown feature(s) {bad}; valid: {', '.join(FEATURES)}")
        self._used.update({f: True for f in names})
        self._build_estimators()
        self.reset(self._n)

    @classmethod
    def from_env(cls, env, params: Mapping[str, Any] | None = None, **kwargs):
        """Build from an env (``env.unwrapped.model`` and its observation layout only)."""
        e = env.unwrapped
        return cls(e.model, e.observation_layout, params, **kwargs)

    @classmethod
    def population(cls, env, thetas: np.ndarray, params: Mapping[str, Any] | None = None):
        """M members (rows of ``thetas``) as one policy over member-major lanes."""
        return cls.from_env(env, params, thetas=thetas)

    @property
    def n_members(self) -> int:
        return self.thetas.shape[0]

    def reset(self, n_lanes: int = 1) -> None:
        if n_lanes % self.n_members:
            raise ValueError(f"{n_lanes} lanes do not split into {self.n_members} members")
        self._n = n_lanes
        self._theta_lanes = np.repeat(self.thetas, n_lanes // self.n_members, axis=0)  # (L, P)
        if self._observer is not None:
            self._observer.reset(n_lanes)
        self._x = np.zeros((n_lanes, 54))
        self.last_desired_force = np.zeros((n_lanes, 16))
        self._steps = np.zeros((n_lanes, 1))       # control steps since the reset
        self._peak = np.zeros((n_lanes, 16))       # running peak of |d_i| (m)

    def reset_lanes(self, lanes: np.ndarray) -> None:
        """Restart the estimators (observer, Kalman filter) and the law's clock and running
        peaks in the lanes of the mask ``lanes`` (new episodes there, as in a vector env)."""
        lanes = np.asarray(lanes, dtype=bool)
        if self._observer is not None:
            self._observer.reset_lanes(lanes)
        if self._x.shape[0] == len(lanes):
            self._x[lanes] = 0.0
            self._steps[lanes] = 0.0
            self._peak[lanes] = 0.0

    def features(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """The used features (L, 16) of the current observation; advances the estimators."""
        m = self.measurements(obs)
        L = m.force.shape[0]
        if L != self._n:
            self.reset(L)
        d, dd, F = m.stroke, m.stroke_vel, m.force
        u = self._used
        phi: dict[str, np.ndarray] = {}
        if u["bias"]:
            phi["bias"] = np.ones_like(d)
        ad = np.abs(d) / self._ds
        if u["stroke"]:
            phi["stroke"] = ad
        if u["velocity"]:
            phi["velocity"] = np.abs(dd) / self._vs
        if u["away"] or u["away_stroke"]:
            s = np.sign(d * dd)
            phi["away"] = s
            phi["away_stroke"] = s * ad
        if u["force"]:
            phi["force"] = np.abs(F) / self._fs
        if u["elapsed"]:
            phi["elapsed"] = np.broadcast_to(np.minimum(self._steps * self._dt / ELAPSED_SCALE_S, 1.0), d.shape)
        if u["peak_stroke"]:
            np.maximum(self._peak, np.abs(d), out=self._peak)
            phi["peak_stroke"] = np.abs(d) / np.maximum(self._peak, self._ds)
        self._steps += 1.0
        if self._observer is not None:
            vabs = self._observer.update(m.base_disp, m.base_vel, F)      # (L, 3)
            va = vabs @ self._P.T                                           # (L, 16)
            gate = (F * va < 0.0).astype(float)
            phi["sky"] = gate
            phi["sky_velocity"] = gate * np.abs(va) / self._vs
            phi["abs_velocity"] = np.abs(va) / self._vs
            if u["hier"]:
                phi["hier"], _ = hierarchical_commands(vabs, F, d, dd, self.params["zeta_kn"])
        if self._lqg is not None:
            g = self._lqg
            y = np.concatenate([m.base_disp, m.base_vel], axis=1)
            x = self._x + (y - self._x @ g.C.T) @ g.L.T
            f_c = -x @ g.K.T
            self._x = x @ g.Phi.T + F @ g.Gamma_F.T
            self.last_desired_force = f_c
            gate = ((f_c - F) * F > 0.0).astype(float)
            phi["lqg"] = gate
            phi["lqg_force"] = gate * np.minimum(np.abs(f_c) / self._fs, _LQG_CAP)
        return phi

    def combine(self, phi: Mapping[str, np.ndarray], weight_offsets: np.ndarray | None = None) -> np.ndarray:
        """The commands (L, 16) of law (S1) from features ``phi`` (:meth:`features`), with
        per-lane weight offsets (L, len(FEATURES)) added to θ (``None``: none; zeros give
        the same commands bit for bit — θ + 0 = θ)."""
        theta = self._theta_lanes if weight_offsets is None else self._theta_lanes + weight_offsets
        z = np.zeros((self._n, 16))
        for j, f in enumerate(FEATURES):
            if self._used[f]:
                z += theta[:, j:j + 1] * phi[f]
        return np.clip(z, 0.0, 1.0)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return shaped_like(obs, self.combine(self.features(obs)))

    def lane_kernel(self) -> StructuredLanes:
        """The compiled twin (:class:`agents.search.structured_lanes.StructuredLanes`): the same
        law, features and estimators, L lanes per numba call (the policy protocol's hook)."""
        return StructuredLanes(self)


def params_from_theta(theta: Sequence[float], base: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The parameter dict with weights θ (ordered as :data:`FEATURES`) over ``base``."""
    theta = [float(t) for t in theta]
    if len(theta) != len(FEATURES):
        raise ValueError(f"theta needs {len(FEATURES)} entries ({', '.join(FEATURES)}), got {len(theta)}")
    p = validate_params(base or {})
    p["weights"] = dict(zip(FEATURES, theta))
    return p
