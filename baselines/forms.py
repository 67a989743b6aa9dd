"""Action forms: low-dimensional actions in [−1, 1] turned into the 16 commands through
named policies (the policies are objects handed in, never names resolved here; each is
stepped through its compiled twin where it has one, :class:`FormAdapter`).

Devices are ordered x-devices 1–8, then y-devices 1–8, at the 8 locations of SPEC §1.3
(one x and one y device at each): device i and device i + 8 share location i. Commands
are normalised voltages v in [0, 1] (SPEC §7, ×10 V). Every form has ``size`` (the action
dimension), ``neutral()`` (the action that reproduces its first policy's commands
exactly, bit for bit) and ``commands(a, *inputs)``, ``a`` of shape (L, size) in [−1, 1]:

============  ==========================================  =================  ==========
form          commands                                    action size        neutral a
============  ==========================================  =================  ==========
``voltage``   v = (a + 1)/2                               16                 (none)
``residual``  v = clip(v_A + scale·a, 0, 1)               16                 0
``scaled``    v = v_A·(a + 1)/2                           16                 +1
``blend``     v = (1 − w)·v_A + w·v_B, w = (a + 1)/2      2 (direction) or   −1
                                                          8 (location)
``gains``     v = clip(g·v_A, 0, 1), g = 1 + range·a      2, 8 or 16         0
``modulate``  the structured law (agents.search.structured) with  len(features)      0
              weights θ_f = θ_f0 + scale·a_f per lane
============  ==========================================  =================  ==========

Per-direction values apply (x, y) to devices 1–8 and 9–16; per-location values
(l_1 … l_8) to devices l and l + 8 alike.

``modulate`` needs a policy with the hook of :class:`agents.search.structured.StructuredPolicy`
(``feature_names``, ``require_features(names)``, ``features(obs)``,
``combine(phi, weight_offsets)``), used by duck typing: baselines never import agents.

:class:`FormAdapter` runs a form over its policies in two phases — ``observe(obs)`` once
per control step (steps the policies' estimators), then ``commands(a)`` — so a learned
agent can choose ``a`` from the same observation. :class:`FormPolicy` holds a constant
action: a scripted controller with the Policy protocol (``reset``, ``act``).

Names (:func:`parse_form_name`, used by :mod:`mr_isolation_env.policy_names`; commas
separate policies on the command line, so none appear here). Values are the physical
parameters, not the action:

* ``blend:A+B@w``, ``blend:A+B@wx/wy``, ``blend:A+B@w1/…/w8`` — weights w in [0, 1];
* ``gains:A@g``, ``gains:A@gx/gy``, 8 or 16 values — gains g ≥ 0;
* ``residual:A@r`` (one value for all 16 devices) or 16 values — r in [−1, 1];
* ``scaled:A@s`` or 16 values — s in [0, 1];
* ``modulate:A@f=dθ/f=dθ`` — offsets dθ of the named weights of a structured law A.

The values follow the **last** ``@`` (outside square brackets); ``blend`` splits its two
policies at its one ``+`` (outside square brackets). So an inner name may hold ``:``,
``/`` and ``@`` (``agent:cmaes``, ``sb3:runs/ppo``, a form with its own values:
``residual:gains:hierarchical@1.2@0.05``); a blend's policy whose name holds ``+`` (a
nested blend, an unusual path) goes in square brackets:
``blend:[blend:hierarchical+passive-on@0.5]+agent:cmaes@0.3``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

#: devices, locations (SPEC §1.3)
N_DEVICES = 16
N_LOCATIONS = 8
#: value groups: how many values and which devices each covers (see :func:`expand`)
GROUP_SIZES: dict[str, int] = {"direction": 2, "location": 8, "device": 16}
#: name prefixes of the forms a policy name can use
FORM_PREFIXES = ("residual", "scaled", "blend", "gains", "modulate")


def expand(values: np.ndarray) -> np.ndarray:
    """Per-group values (L, 1 | 2 | 8 | 16) → per-device (L, 16): one value for all; (x, y)
    for devices 1–8 and 9–16; per location l for devices l and l + 8 (SPEC §1.3)."""
    k = values.shape[1]
    if k == 1:
        return np.repeat(values, N_DEVICES, axis=1)
    if k == 2:
        return np.repeat(values, N_LOCATIONS, axis=1)
    if k == N_LOCATIONS:
        return np.tile(values, (1, 2))
    if k == N_DEVICES:
        return values
    raise ValueError(f"{k} values: expected 1, 2 (per direction), 8 (per location) or 16 (per device)")


def _group(name: str, groups: str, allowed: Sequence[str]) -> int:
    if groups not in allowed:
        raise ValueError(f"{name} groups: {groups!r} is not one of {', '.join(allowed)}")
    return GROUP_SIZES[groups]


class Form:
    """Base of the action forms: ``n_policies`` inner policies, ``size``, ``neutral()``,
    ``inputs(policies, obs)`` (what ``commands`` needs of this step) and ``commands``."""

    name = "form"
    n_policies = 1
    size = N_DEVICES

    def neutral(self) -> np.ndarray:
        raise ValueError(f"the {self.name!r} action form has no neutral action (no base policy)")

    def bind(self, policies: Sequence[Any]) -> None:
        """Check the policies (count, hooks) before the first step."""
        if len(policies) != self.n_policies:
            raise ValueError(f"the {self.name!r} form takes {self.n_policies} policies, got {len(policies)}")

    def inputs(self, policies: Sequence[Any], obs: np.ndarray) -> tuple:
        """Each policy's commands (L, 16) on the batch ``obs`` (L, n)."""
        L = obs.shape[0]
        return tuple(np.asarray(p.act(obs), dtype=float).reshape(L, N_DEVICES) for p in policies)

    def commands(self, a: np.ndarray, *inputs: Any) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def action_for(self, values: Sequence[float]) -> np.ndarray:  # pragma: no cover - abstract
        """The action (size,) whose commands are those of the physical ``values``."""
        raise NotImplementedError


class Voltage(Form):
    """v = (a + 1)/2: the agent sets the 16 commands itself."""

    name, n_policies = "voltage", 0

    def commands(self, a: np.ndarray) -> np.ndarray:
        return 0.5 * (a + 1.0)


class Residual(Form):
    """v = clip(v_A + scale·a, 0, 1) (``scale`` in (0, 1], commands)."""

    name = "residual"

    def __init__(self, scale: float = 0.5) -> None:
        if not (isinstance(scale, (int, float)) and 0 < scale <= 1):
            raise ValueError(f"residual scale must be in (0, 1], got {scale!r}")
        self.scale = float(scale)

    def neutral(self) -> np.ndarray:
        return np.zeros(N_DEVICES)

    def commands(self, a: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.clip(v + self.scale * a, 0.0, 1.0)

    def action_for(self, values: Sequence[float]) -> np.ndarray:
        r = np.broadcast_to(np.asarray(values, dtype=float), (N_DEVICES,))
        return np.asarray(r / self.scale)


class Scaled(Form):
    """v = v_A·(a + 1)/2: the action sets each device's bound under A's command."""

    name = "scaled"

    def neutral(self) -> np.ndarray:
        return np.ones(N_DEVICES)

    def commands(self, a: np.ndarray, v: np.ndarray) -> np.ndarray:
        return v * 0.5 * (a + 1.0)

    def action_for(self, values: Sequence[float]) -> np.ndarray:
        s = np.broadcast_to(np.asarray(values, dtype=float), (N_DEVICES,))
        return 2.0 * s - 1.0


class Blend(Form):
    """v = (1 − w)·v_A + w·v_B, w = (a + 1)/2 per direction (2) or per location (8)."""

    name, n_policies = "blend", 2

    def __init__(self, groups: str = "direction") -> None:
        self.groups = groups
        self.size = _group("blend", groups, ("direction", "location"))

    def neutral(self) -> np.ndarray:
        return -np.ones(self.size)

    def commands(self, a: np.ndarray, va: np.ndarray, vb: np.ndarray) -> np.ndarray:
        w = expand(0.5 * (a + 1.0))
        return (1.0 - w) * va + w * vb

    def action_for(self, values: Sequence[float]) -> np.ndarray:
        return 2.0 * np.asarray(values, dtype=float) - 1.0


class Gains(Form):
    """v = clip(g·v_A, 0, 1), g = 1 + gain_range·a per direction, location or device."""

    name = "gains"

    def __init__(self, groups: str = "direction", gain_range: float = 1.0) -> None:
        self.groups = groups
        self.size = _group("gains", groups, tuple(GROUP_SIZES))
        if not (isinstance(gain_range, (int, float)) and math.isfinite(gain_range) and gain_range > 0):
            raise ValueError(f"gain_range must be a finite number > 0, got {gain_range!r}")
        self.gain_range = float(gain_range)

    def neutral(self) -> np.ndarray:
        return np.zeros(self.size)

    def commands(self, a: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.clip(expand(1.0 + self.gain_range * a) * v, 0.0, 1.0)

    def action_for(self, values: Sequence[float]) -> np.ndarray:
        return (np.asarray(values, dtype=float) - 1.0) / self.gain_range


class Modulate(Form):
    """A structured law's weights θ_f = θ_f0 + scale·a_f (per lane) for the named features."""

    name = "modulate"

    def __init__(self, features: Sequence[str], scale: float = 0.2) -> None:
        self.features = tuple(features)
        if not self.features or len(set(self.features)) != len(self.features):
            raise ValueError(f"modulate: name one or more distinct features, got {list(self.features)}")
        if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0):
            raise ValueError(f"modulate scale must be a finite number > 0, got {scale!r}")
        self.scale = float(scale)
        self.size = len(self.features)
        self._idx: list[int] = []

    def bind(self, policies: Sequence[Any]) -> None:
        super().bind(policies)
        p = policies[0]
        if not all(hasattr(p, h) for h in ("feature_names", "require_features", "features", "combine")):
            raise ValueError(f"modulate needs a structured law (agents.search.structured.StructuredPolicy, "
                             f"e.g. agent:cmaes), got {type(p).__name__}")
        bad = [f for f in self.features if f not in p.feature_names]
        if bad:
            raise ValueError(f"modulate: unknown feature(s) {bad}; valid: {', '.join(p.feature_names)}")
        self._idx = [p.feature_names.index(f) for f in self.features]
        self._n_weights = len(p.feature_names)
        p.require_features(self.features)

    def neutral(self) -> np.ndarray:
        return np.zeros(self.size)

    def inputs(self, policies: Sequence[Any], obs: np.ndarray) -> tuple:
        return policies[0], policies[0].features(obs)

    def commands(self, a: np.ndarray, policy: Any, phi: Mapping[str, np.ndarray]) -> np.ndarray:
        off = np.zeros((a.shape[0], self._n_weights))
        off[:, self._idx] = self.scale * a
        return policy.combine(phi, off)

    def action_for(self, values: Sequence[float]) -> np.ndarray:
        return np.asarray(values, dtype=float) / self.scale


class FormAdapter:
    """A form over its policies, in two phases per control step: :meth:`observe` (steps the
    policies), then :meth:`commands` from an action batch (L, size) or one action (size,).

    ``compiled`` (default True): each policy with a compiled twin
    (:func:`mr_isolation_env.policy.lane_kernel`: hierarchical, clipped-optimal, the
    structured law) is stepped through it — one numba call per policy and step, the same
    commands as the NumPy reference to ~1e-15; ``references`` keeps the objects handed in."""

    def __init__(self, form: Form, policies: Sequence[Any], compiled: bool = True) -> None:
        from mr_isolation_env.policy import lane_kernel

        self.references = list(policies)
        policies = [(lane_kernel(p) or p) if compiled else p for p in policies]
        form.bind(policies)
        self.form, self.policies = form, list(policies)
        self.compiled = compiled
        self.n_lanes = 0
        self._inputs: tuple = ()

    @property
    def size(self) -> int:
        return self.form.size

    def reset(self, n_lanes: int = 1) -> None:
        self.n_lanes = int(n_lanes)
        for p in self.policies:
            if hasattr(p, "reset"):
                p.reset(self.n_lanes)

    def reset_lanes(self, lanes: np.ndarray) -> None:
        for p in self.policies:
            if hasattr(p, "reset_lanes"):
                p.reset_lanes(lanes)

    def observe(self, obs: np.ndarray) -> None:
        obs = np.atleast_2d(obs)
        if obs.shape[0] != self.n_lanes:
            self.reset(obs.shape[0])
        self._inputs = self.form.inputs(self.policies, obs)

    def commands(self, action: np.ndarray) -> np.ndarray:
        a = np.clip(np.asarray(action, dtype=float).reshape(-1, self.form.size), -1.0, 1.0)
        if a.shape[0] == 1 and self.n_lanes > 1:
            a = np.repeat(a, self.n_lanes, axis=0)
        return self.form.commands(a, *self._inputs)


class FormPolicy:
    """A form at a constant ``action`` (size,) in [−1, 1] over its policies: a scripted
    controller (``reset(n_lanes)``, ``reset_lanes``, ``act(obs)``; obs (L, n) or (n,))."""

    def __init__(self, form: Form, policies: Sequence[Any], action: Sequence[float] | None = None,
                 name: str | None = None, compiled: bool = True) -> None:
        self.adapter = FormAdapter(form, policies, compiled)
        a = form.neutral() if action is None else np.asarray(action, dtype=float).reshape(-1)
        if a.shape != (form.size,) or not np.all(np.isfinite(a)) or np.any(np.abs(a) > 1.0):
            raise ValueError(f"{form.name} action: {form.size} finite values in [-1, 1], got {a.tolist()}")
        self.action = a
        self.name = name or form.name
        self.reset(1)

    def reset(self, n_lanes: int = 1) -> None:
        self.adapter.reset(n_lanes)

    def reset_lanes(self, lanes: np.ndarray) -> None:
        self.adapter.reset_lanes(lanes)

    def act(self, obs: np.ndarray) -> np.ndarray:
        self.adapter.observe(obs)
        v = self.adapter.commands(self.action)
        return v[0] if np.ndim(obs) == 1 else v

    __call__ = act

    def act_into(self, obs: np.ndarray, out: np.ndarray) -> None:
        """``act`` on a batch (L, n), written into ``out`` (L, 16)."""
        out[:] = self.act(obs)

    def lane_kernel(self) -> "FormPolicy | None":
        """This policy when its inner policies run compiled (the policy protocol's hook:
        the harness then hands it the batch's rows in place), else None."""
        return self if self.adapter.compiled else None

    def as_reference(self) -> "FormPolicy":
        """The same form and action over the inner policies' NumPy references."""
        return FormPolicy(self.adapter.form, self.adapter.references, self.action, self.name,
                          compiled=False)


# -- names ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class FormName:
    """A parsed form name: ``kind``, the inner policy names, the physical values (a tuple,
    or for ``modulate`` the feature offsets)."""

    kind: str
    inner: tuple[str, ...]
    values: tuple[float, ...] | dict[str, float]


def is_form_name(name: str) -> bool:
    return isinstance(name, str) and name.partition(":")[0] in FORM_PREFIXES and ":" in name


def _top_level(text: str, sep: str) -> list[int]:
    """Positions of ``sep`` outside square brackets."""
    depth, out = 0, []
    for i, c in enumerate(text):
        depth += c == "["
        depth -= c == "]"
        if depth < 0:
            raise ValueError(f"unbalanced ']' in {text!r}")
        if c == sep and depth == 0:
            out.append(i)
    if depth:
        raise ValueError(f"unbalanced '[' in {text!r}")
    return out


def _unwrap(inner: str) -> str:
    inner = inner.strip()
    if inner.startswith("[") and inner.endswith("]") and not _top_level(inner[1:-1], "]"):
        inner = inner[1:-1].strip()
    if not inner:
        raise ValueError("an empty policy name")
    return inner


def _number(text: str, what: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise ValueError(f"{what}: {text!r} is not a number") from None
    if not math.isfinite(x):
        raise ValueError(f"{what}: {text!r} is not finite")
    return x


#: per form: allowed value counts and the physical range of each value
_COUNTS = {"blend": (1, 2, 8), "gains": (1, 2, 8, 16), "residual": (1, 16), "scaled": (1, 16)}
_RANGES = {"blend": (0.0, 1.0, "weights w"), "gains": (0.0, math.inf, "gains g"),
           "residual": (-1.0, 1.0, "residuals r"), "scaled": (0.0, 1.0, "scales s")}
GRAMMAR = ("blend:A+B@w (or @wx/wy, or 8 per-location weights), gains:A@g (or @gx/gy, 8 or 16 values), "
           "residual:A@r (or 16 values), scaled:A@s (or 16 values), modulate:A@feature=dθ/feature=dθ; "
           "a blend's policy whose name holds '+' goes in [brackets]")


def parse_form_name(name: str) -> FormName:
    """Parse a form name (module docstring); ``ValueError`` says what is wrong."""
    kind, _, rest = name.partition(":")
    if kind not in FORM_PREFIXES:
        raise ValueError(f"not a form name (prefixes {', '.join(FORM_PREFIXES)})")
    ats = _top_level(rest, "@")
    if not ats:
        raise ValueError(f"no '@VALUES' after the policy; grammar: {GRAMMAR}")
    head, vals = rest[:ats[-1]], rest[ats[-1] + 1:]
    if kind == "blend":
        plus = _top_level(head, "+")
        if len(plus) != 1:
            raise ValueError(f"blend takes two policies A+B with one '+' between them, found {len(plus)} "
                             "(put a name holding '+' in [brackets])")
        inner = (_unwrap(head[:plus[0]]), _unwrap(head[plus[0] + 1:]))
    else:
        inner = (_unwrap(head),)
    parts = vals.split("/")
    if kind == "modulate":
        offsets: dict[str, float] = {}
        for p in parts:
            f, eq, v = p.partition("=")
            if not eq or not f.strip():
                raise ValueError(f"modulate values are feature=dθ separated by '/', got {p!r}")
            if f.strip() in offsets:
                raise ValueError(f"modulate: feature {f.strip()!r} given twice")
            offsets[f.strip()] = _number(v, f"modulate offset of {f.strip()!r}")
        return FormName(kind, inner, offsets)
    values = tuple(_number(p, f"{kind} value") for p in parts)
    if len(values) not in _COUNTS[kind]:
        raise ValueError(f"{kind} takes {' or '.join(map(str, _COUNTS[kind]))} values, got {len(values)}")
    lo, hi, what = _RANGES[kind]
    bad = [v for v in values if not lo <= v <= hi]
    if bad:
        raise ValueError(f"the {what} of {kind} must lie in [{lo:g}, {hi:g}], got {bad}")
    return FormName(kind, inner, values)


def form_name(parsed: FormName) -> str:
    """The name of a parsed form (the inverse of :func:`parse_form_name`; a blend's policy
    whose name holds '+' is bracketed)."""
    def inner(n: str) -> str:
        return f"[{n}]" if parsed.kind == "blend" and "+" in n else n

    if parsed.kind == "modulate":
        vals = "/".join(f"{f}={v!r}" for f, v in parsed.values.items())
    else:
        vals = "/".join(repr(float(v)) for v in parsed.values)
    return f"{parsed.kind}:{'+'.join(inner(n) for n in parsed.inner)}@{vals}"


def form_of(parsed: FormName) -> tuple[Form, np.ndarray]:
    """The form and constant action of a parsed name (its physical values in the action's range)."""
    v = parsed.values
    if parsed.kind == "modulate":
        form: Form = Modulate(tuple(v), scale=max(1.0, *(abs(x) for x in v.values())))
        return form, form.action_for(list(v.values()))
    if parsed.kind == "blend":
        form = Blend("location" if len(v) == N_LOCATIONS else "direction")
        return form, form.action_for(np.broadcast_to(v, (form.size,)))
    if parsed.kind == "gains":
        groups = {1: "direction", 2: "direction", 8: "location", 16: "device"}[len(v)]
        form = Gains(groups, gain_range=max(1.0, *(abs(x - 1.0) for x in v)))
        return form, form.action_for(np.broadcast_to(v, (form.size,)))
    form = Residual(1.0) if parsed.kind == "residual" else Scaled()
    return form, form.action_for(v)


def merge_env_configs(name: str, configs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """One env config for several inner policies: their observation fields joined, any
    other key they set must agree (``ValueError`` otherwise)."""
    from mr_isolation_env.policy import join_env_config

    def conflict(k: str, have: Any, want: Any) -> ValueError:
        return ValueError(f"policy {name!r}: its policies need different env configs "
                          f"({k}={have!r} and {k}={want!r})")

    out: dict[str, Any] = {}
    for cfg in configs:
        out = join_env_config(out, cfg, conflict)
    return out


def form_factory(name: str, resolve: Callable[[str], Callable[[Any], Any]]) -> Callable[[Any], FormPolicy]:
    """The factory (env -> :class:`FormPolicy`) of a form name; inner names go through
    ``resolve`` (name -> factory). ``KeyError`` with a clear message on a bad name."""
    try:
        parsed = parse_form_name(name)
        form_of(parsed)  # the values are checked now, not at the first env
    except ValueError as exc:
        raise KeyError(f"policy {name!r}: {exc}") from None
    inner = []
    for n in parsed.inner:
        try:
            inner.append(resolve(n))
        except KeyError as exc:
            raise KeyError(f"policy {name!r}: inner policy {n!r}: {exc.args[0] if exc.args else exc}") from None
    try:
        env_config = merge_env_configs(name, [getattr(f, "env_config", None) or {} for f in inner])
    except ValueError as exc:
        raise KeyError(str(exc)) from None

    def factory(env) -> FormPolicy:
        form, action = form_of(parsed)
        try:
            return FormPolicy(form, [f(env) for f in inner], action, name=name)
        except ValueError as exc:
            raise ValueError(f"policy {name!r}: {exc}") from None

    factory.env_config = env_config
    return factory
